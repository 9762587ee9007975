"""Real-image benchmark on the 4 Human3.6M frames in ``../shared/data/h36m`` (issue 5 acceptance).

Fits the ground-truth 2D (17 H36M joints, fitted in the body's own ``h36m17`` layout) with the
true intrinsics (focal length and principal point; the 2D is first undistorted with the camera's
own radial and tangential coefficients, which the fitter's pinhole camera does not model:
``--keep-distortion`` fits it as it is, up to 2.4 px off), and, when the bundled detector is
installed, the detector's 2D on the images (undistorted likewise). Prints PA-MPJPE (mm) on the 12
limb joints (hips, knees, ankles, shoulders, elbows, wrists) against the ground-truth 3D, per frame
and on average, and whether the fitted body faces the right way.

H36M joint order (checked against the images): pelvis, r_hip, r_knee, r_ankle, l_hip, l_knee,
l_ankle, spine, thorax, neck/nose, head, l_shoulder, l_elbow, l_wrist, r_shoulder, r_elbow, r_wrist.
Human3.6M is evaluation-only data: never commit its images or renders of them.

    python tests/benchmarks/bench_fit_h36m.py [--detector blazepose] [--pose-prior gmm] [--overlays DIR]
    python tests/benchmarks/bench_fit_h36m.py --detector none --yaw-offsets 0,15,30
    python tests/benchmarks/bench_fit_h36m.py --detector none --jitter 5
    python tests/benchmarks/bench_fit_h36m.py --detector none --jitter 5 --priors-dir DIR --json out.json

With 4 frames the figure is noisy: which depth basin wins (an arm in front of or behind the
body) flips with small changes, worth +-50 mm on a frame. ``--yaw-offsets`` reruns the GT-2D fits
with the orientation hypotheses turned by each offset (degrees) and prints the mean over all runs;
``--jitter N`` reruns them on the 2D moved by 0.3 px of noise, N times (the mean over such runs
is the figure to compare: a single run's can move by 10 mm with rounding-level changes).
``--truth-start`` also refits the last stage from the body fitted to the ground-truth 3D and
prints its energy next to the winner's: when the truth's basin has the higher energy the
objective (the prior) is at fault, when it has the lower one the search is.
``--corpus-nearest`` prints, per frame, the PA-MPJPE of the pose corpus' closest pose to the
truth (every split and its left/right mirror, anny's rest shape): how far the truth lies from
what the priors were trained on; and, for the arms' and legs' joints of the body fitted to the
truth, how far each joint's rotation is from every corpus pose's, split into where the bone
points (swing) and its turn about itself (twist, against the corpus' 1st-99th percentiles).
``--priors-dir DIR`` fits with the prior files in DIR (e.g. a GMM retrained with another EM seed
by ``python -m smplify.priors train gmm --seed 3 --out-dir DIR``; the files DIR lacks are the
shipped ones), as ``bench_prior_seeds.py`` does for each seed; ``--json`` writes the figures.
``--masks blazepose`` gives every fit (ground-truth and detected 2D) the person's mask from the
bundled detector, undistorted like the 2D (Human3.6M has no annotated masks), and fits with the
silhouette term (``with_silhouette``; ``--set silhouette_stages.0.weights.silhouette=W`` for another weight).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "h36m"
LIMBS = [1, 2, 3, 4, 5, 6, 11, 12, 13, 14, 15, 16]


#: ``--jitter``: standard deviation of the noise added to the ground-truth 2D, pixels (well under
#: the annotations' own error, so a fit that moves with it is on a knife edge between basins).
JITTER_PX = 0.3


def _distort(xn: np.ndarray, k: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Human3.6M's lens model on normalised image points ``(N, 2)``: radial ``k1..k3`` and its
    tangential ``p1, p2`` (the dataset's own convention, not OpenCV's)."""
    r2 = (xn ** 2).sum(-1, keepdims=True)
    radial = 1 + k[0] * r2 + k[1] * r2 ** 2 + k[2] * r2 ** 3
    tan = p[0] * xn[:, 1:2] + p[1] * xn[:, 0:1]
    return xn * (radial + tan) + np.array([p[1], p[0]]) * r2


def undistort(uv: np.ndarray, cam: dict) -> np.ndarray:
    """``(N, 2)`` distorted pixels of an H36M camera -> pinhole pixels (fixed-point inversion of
    :func:`_distort`; exact to 1e-6 px on the benchmark's frames, where the ground-truth 2D is the
    distorted projection of the ground-truth 3D)."""
    f, c = cam["f"][:, 0], cam["c"][:, 0]
    k, p = cam["k"].ravel(), cam["p"].ravel()
    xd = (uv - c) / f
    xn = xd.copy()
    for _ in range(50):
        xn = xn + (xd - _distort(xn, k, p))
    return xn * f + c


def undistort_image_map(img: np.ndarray, cam: dict) -> np.ndarray:
    """An ``(H, W)`` float map of the distorted image resampled at the pinhole pixels (the inverse
    of :func:`undistort` for images: each pinhole pixel reads where the lens put it)."""
    import cv2

    H, W = img.shape[:2]
    f, c = cam["f"][:, 0], cam["c"][:, 0]
    xs, ys = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    xn = (np.stack([xs.ravel(), ys.ravel()], 1) - c) / f
    src = _distort(xn, cam["k"].ravel(), cam["p"].ravel()) * f + c - 0.5
    mx, my = (src[:, k].reshape(H, W).astype(np.float32) for k in (0, 1))
    return cv2.remap(img.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def blazepose_mask(detector, img: np.ndarray, cam: dict | None):
    """The first person's ``roi+selfie`` mask from ``detector`` (undistorted like the 2D unless
    ``cam`` is ``None``), or ``None``."""
    from smplify.keypoints import PersonMask

    people = detector.detect(img)
    if not people or people[0].mask is None:
        return None
    m = people[0].mask
    return m if cam is None else PersonMask.from_full(undistort_image_map(m.full(), cam), m.source)


def use_priors_dir(folder: Path) -> Path:
    """Make the priors load from ``folder``: a temporary copy of the shipped ``priors/data`` with
    ``folder``'s files on top becomes ``smplify.priors.corpus.DATA_DIR`` (the loaders read it at
    call time). Returns the temporary folder (removed at exit)."""
    import atexit

    import smplify.priors.corpus as corpus

    folder = Path(folder)
    if not folder.is_dir():
        raise SystemExit(f"--priors-dir {folder}: no such folder; write one with "
                         "python -m smplify.priors train gmm --out-dir DIR")
    tmp = Path(tempfile.mkdtemp(prefix="smplify-priors-"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    for src in (corpus.DATA_DIR, folder):
        for f in src.iterdir():
            if f.is_file():
                shutil.copy2(f, tmp / f.name)
    corpus.DATA_DIR = tmp
    return tmp


def procrustes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ma, mb = a.mean(0), b.mean(0)
    A, B = a - ma, b - mb
    U, S, Vt = np.linalg.svd(A.T @ B)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    return (S * np.diag(D)).sum() / (A * A).sum() * A @ R + mb


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--detector", default="blazepose", help="detector for the second run ('none' to skip)")
    ap.add_argument("--pose-prior", default=None, help="gmm (default), vae, l2, none")
    ap.add_argument("--hypotheses", type=int, default=None)
    ap.add_argument("--yaw-offsets", default="0", help="comma-separated degrees added to the hypotheses' yaws; "
                    "each offset is one more GT-2D run, the mean over all runs is printed")
    ap.add_argument("--jitter", type=int, default=0, metavar="N",
                    help=f"also refit the GT 2D N times with the keypoints moved by N(0, {JITTER_PX} px) noise "
                         "(seeds 1..N) and print the mean over all GT-2D fits: the figure's spread")
    ap.add_argument("--truth-start", action="store_true", help="also refit from the ground-truth 3D pose "
                    "(GT-2D runs): is the winner's basin lower in energy than the truth's?")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="FitConfig override, e.g. hypotheses.depth_search=4 (repeatable)")
    ap.add_argument("--overlays", default=None, metavar="DIR", help="write overlay PNGs here (never commit them)")
    ap.add_argument("--corpus-nearest", action="store_true",
                    help="also print each frame's closest pose in the whole pose corpus (PA-MPJPE)")
    ap.add_argument("--priors-dir", type=Path, default=None, metavar="DIR",
                    help="prior files to fit with instead of the shipped ones (missing files: the shipped)")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH", help="also write the figures here")
    ap.add_argument("--masks", choices=("none", "blazepose"), default="none",
                    help="give every fit the person's BlazePose mask (roi+selfie, undistorted like the 2D), "
                         "for the silhouette term")
    ap.add_argument("--keep-distortion", action="store_true",
                    help="fit the 2D as given, without removing the lens distortion (the figures before 2026-12-18)")
    args = ap.parse_args(argv)
    if not (DATA / "test_h36m_body3d.npz").exists():
        print(f"skipped: {DATA} not found")
        return 0
    torch.set_num_threads(1)
    if args.priors_dir is not None:
        use_priors_dir(args.priors_dir)
        print(f"priors: the files of {args.priors_dir}, the rest shipped")
    from smplify.api import fit_keypoints
    from smplify.body.registry import load_body_model
    from smplify.camera import Camera
    from smplify.fitting.config import FitConfig, HypothesesConfig
    from smplify.fitting.fitter import facing_direction
    from smplify.keypoints import Keypoints2D

    cfg = FitConfig()
    if args.pose_prior:
        cfg = cfg.replace(priors=dataclasses.replace(cfg.priors, pose_prior=args.pose_prior))
    if args.hypotheses:
        cfg = cfg.replace(hypotheses=HypothesesConfig(tuple(360.0 * i / args.hypotheses for i in range(args.hypotheses))))
    if args.masks == "blazepose":
        from smplify.fitting.silhouette_rows import with_silhouette

        cfg = with_silhouette(cfg)  # before --set, which may change its stage
    if args.set:
        from smplify.fitting.config import apply_overrides

        cfg = apply_overrides(cfg, args.set)
    body = load_body_model("anny")
    d = np.load(DATA / "test_h36m_body3d.npz")
    cams = pickle.load(open(DATA / "cameras.pkl", "rb"))
    offsets = [float(x) for x in args.yaw_offsets.split(",")]
    base_yaws = cfg.hypotheses.yaws_deg
    runs = [(f"GT 2D{'' if o == 0 else f' +{o:g}deg'}", None, o, 0) for o in offsets]
    runs += [(f"GT 2D jitter {k}", None, offsets[0], k) for k in range(1, args.jitter + 1)]
    det = None
    if args.detector != "none":
        try:
            from smplify.detectors.registry import create_detector

            det = create_detector(args.detector)
            runs.append((f"{args.detector} 2D", det, offsets[0], 0))
        except Exception as e:  # noqa: BLE001
            print(f"detector {args.detector!r} unavailable: {e}")
    mask_det, masks = None, {}
    if args.masks == "blazepose":
        from smplify.detectors.blazepose import BlazePoseDetector

        mask_det = BlazePoseDetector(num_threads=1, masks="roi+selfie")
    print(f"H36M benchmark: {len(d['imgname'])} frames, PA-MPJPE on 12 limb joints, true intrinsics, "
          f"pose prior {cfg.priors.pose_prior}, {len(cfg.hypotheses.yaws_deg)} yaws + "
          f"{cfg.hypotheses.retrieved} retrieved starts")
    all_gt, report = [], {"frames": [str(n) for n in d["imgname"]], "runs": {}}
    if args.corpus_nearest:
        report["corpus_nearest_mm"] = _corpus_nearest(body, d)
        _joint_coverage(body, d, cfg)
    for label, detector, off, seed in runs:
        cfg = cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, yaws_deg=tuple(y + off for y in base_yaws)))
        errs = []
        for i, name in enumerate(d["imgname"]):
            subj, rest = name.split("/")[0], name.split("/")[1]
            cam_id = rest.split(".")[1]
            c = cams[(subj, cam_id)]
            path = DATA / name
            import cv2

            img = cv2.imread(str(path))
            H, W = img.shape[:2]
            cam = Camera(float(c["f"][0, 0]), float(c["f"][1, 0]), float(c["c"][0, 0]), float(c["c"][1, 0]), W, H)
            if detector is None:
                part = d["part"][i].copy()
                if seed:
                    rng = np.random.default_rng(1000 * seed + i)
                    part[:, :2] += rng.normal(0.0, JITTER_PX, size=part[:, :2].shape)
                if not args.keep_distortion:
                    part[:, :2] = undistort(part[:, :2], c)
                people = [Keypoints2D("h36m17", part[:, :2], part[:, 2])]
            else:
                people = detector.detect(img, image_path=str(path))
                if not people:
                    print(f"  {name}: no person detected")
                    continue
                people = people[:1]
                if not args.keep_distortion:
                    kp = people[0]
                    people = [Keypoints2D(kp.layout, undistort(np.asarray(kp.xy, np.float64), c), kp.conf,
                                          bbox=kp.bbox, score=kp.score, points3d=kp.points3d)]
            if mask_det is not None:
                if i not in masks:
                    masks[i] = blazepose_mask(mask_det, img, None if args.keep_distortion else c)
                people = [people[0].with_mask(masks[i])]
            t0 = time.perf_counter()
            res = fit_keypoints(people, cam, model=body, config=cfg, image_path=str(path))
            dt = time.perf_counter() - t0
            p = res.people[0]
            if not p.ok:
                print(f"  {name}: not fitted ({p.quality.warnings})")
                continue
            # 3D in the H36M layout: the body regresses it directly
            with torch.no_grad():
                out = body(**{k: torch.as_tensor(v)[None] for k, v in p.params().items()}, layout="h36m17")
            fit3d = out.keypoints[0].numpy()
            gt = d["S"][i][:, :3]
            e = np.linalg.norm(procrustes(fit3d[LIMBS], gt[LIMBS]) - gt[LIMBS], axis=-1).mean() * 1000
            # facing: GT torso normal from hips and shoulders vs the fit's
            def normal(k):
                across = k[4] - k[1] + k[11] - k[14]          # right -> left
                up = k[8] - k[0]                              # pelvis -> thorax
                n = np.cross(across, up)                      # body front (model +z)
                return n / np.linalg.norm(n)
            ok_face = float(normal(fit3d) @ normal(gt)) > 0
            errs.append(e)
            print(f"  {label:<14} {name:<68} PA-MPJPE {e:6.1f} mm  facing {'ok' if ok_face else 'WRONG'}  "
                  f"reproj {p.quality.reproj_median_px:5.1f} px  {dt:.2f} s")
            if args.truth_start and detector is None:
                et, pt = _truth_start(body, people[0], cam, cfg, gt)
                from smplify.fitting.terms import build_priors

                winner = {k: torch.as_tensor(v, dtype=torch.float32)[None] for k, v in p.params().items()}
                ew, pw = _refit_last(body, people[0], cam, cfg, build_priors(body, cfg.priors), winner, gt)
                print(f"  {'':<14} truth start: energy {et:7.2f}, PA-MPJPE {pt:6.1f} mm; winner refined alike: energy "
                      f"{ew:7.2f}, PA-MPJPE {pw:6.1f} mm (as fitted {p.quality.energy:7.2f}) -> "
                      f"{'search' if et < ew else 'objective'} problem")
            if args.overlays:
                _overlay(res, img, body, Path(args.overlays) / f"h36m_{i}_{label.split()[0]}{'' if off == 0 else f'_{off:g}'}.png")
        report["runs"][label] = [round(float(e), 2) for e in errs]
        if errs:
            print(f"{label}: mean PA-MPJPE {np.mean(errs):.1f} mm over {len(errs)} frames (target <= 60)")
            if detector is None:
                all_gt += errs
    if (len(offsets) > 1 or args.jitter) and all_gt and len(all_gt) % len(d["imgname"]) == 0:
        per_run = np.asarray(all_gt).reshape(-1, len(d["imgname"])).mean(1)
        print(f"GT 2D over yaw offsets {args.yaw_offsets}{f' and {args.jitter} jitters' if args.jitter else ''}: "
              f"mean PA-MPJPE {np.mean(all_gt):.1f} mm over {len(all_gt)} fits (per run {per_run.min():.1f}-"
              f"{per_run.max():.1f}, per frame " + ", ".join(
                  f"{np.mean(all_gt[i::len(d['imgname'])]):.1f}" for i in range(len(d["imgname"]))) + ")")
    if all_gt and len(all_gt) % len(d["imgname"]) == 0:
        report["gt2d_mean_mm"] = round(float(np.mean(all_gt)), 2)
        report["gt2d_per_frame_mm"] = [round(float(np.mean(all_gt[i::len(d["imgname"])])), 2)
                                       for i in range(len(d["imgname"]))]
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


def _corpus_nearest(body, d) -> list[float]:
    """Per frame, the PA-MPJPE (mm, 12 limb joints) of the closest of all the pose corpus' poses
    (every split, plus their left/right mirror; anny's rest shape) to the ground-truth 3D."""
    from smplify.priors.corpus import load_corpus
    from smplify.priors.mocap import CMU_MB_BONES
    from smplify.priors.pose_prior import mirror_pose

    pose = load_corpus("all")
    pose = torch.as_tensor(np.concatenate([pose, mirror_pose(pose, CMU_MB_BONES[1:])]), dtype=torch.float32)
    with torch.no_grad():
        kp = []
        for chunk in pose.split(2048):
            z = body.zero_params(len(chunk))
            kp.append(body(chunk, z["shape"], z["global_orient"], z["transl"], layout="h36m17").keypoints[:, LIMBS])
        kp = torch.cat(kp).double()
    import roma

    out = []
    for i, name in enumerate(d["imgname"]):
        gt = torch.as_tensor(d["S"][i][LIMBS, :3], dtype=torch.float64).expand_as(kp)
        # every corpus pose aligned onto the truth at once (similarity Procrustes, as procrustes())
        R, t, s = roma.rigid_points_registration(kp, gt, compute_scaling=True)
        fit = s[:, None, None] * kp @ R.transpose(1, 2) + t[:, None]
        err = ((fit - gt).norm(dim=-1).mean(-1) * 1000).numpy()
        j = int(err.argmin())
        out.append(round(float(err[j]), 1))
        print(f"  corpus nearest  {name:<68} PA-MPJPE {err[j]:6.1f} mm (of {len(err)} poses)")
    print(f"corpus nearest: mean {np.mean(out):.1f} mm over {len(out)} frames")
    return out


def _joint_coverage(body, d, cfg) -> None:
    """Per frame and limb joint of the body fitted to the truth (:func:`_body_on_truth`): the
    rotation's distance to the nearest corpus pose's (every split and its mirror, degrees), the
    same for the swing alone (where the bone points), and the twist about the bone against the
    corpus' 1st-99th percentiles (:func:`smplify.priors.pose_prior.swing_twist`)."""
    import roma

    from smplify.fitting.terms import build_priors
    from smplify.priors.corpus import load_corpus
    from smplify.priors.gmm import bone_axes
    from smplify.priors.mocap import CMU_MB_BONES
    from smplify.priors.pose_prior import mirror_pose, swing_twist

    joints = ("LeftArm", "LeftForeArm", "RightArm", "RightForeArm", "LeftUpLeg", "LeftLeg",
              "RightUpLeg", "RightLeg")
    names = list(body.joint_names[1:])
    cols = [names.index(j) for j in joints]
    axes = torch.as_tensor(bone_axes(body, joints))
    pose = load_corpus("all")
    pose = torch.as_tensor(np.concatenate([pose, mirror_pose(pose, CMU_MB_BONES[1:])])[:, cols]).double()
    R = roma.rotvec_to_rotmat(pose)
    twist = swing_twist(pose, axes)[1]
    bone = (R @ axes[:, :, None])[..., 0]  # where the bone points (the twist leaves its axis)
    lo, hi = np.rad2deg(np.percentile(twist.numpy(), [1, 99], axis=0))
    priors = build_priors(body, cfg.priors)
    for i, name in enumerate(d["imgname"]):
        p = _body_on_truth(body, priors, d["S"][i][:, :3])["pose"][0, cols].double()
        tw = swing_twist(p, axes)[1]
        Rp = roma.rotvec_to_rotmat(p)
        b = (Rp @ axes[:, :, None])[..., 0]
        full = torch.rad2deg(roma.rotmat_geodesic_distance(R, Rp)).min(0).values
        near = torch.rad2deg(torch.acos((bone * b).sum(-1).clamp(-1, 1))).min(0).values
        cells = [f"{j} {f:.0f}/{n:.0f}/{t:+.0f} ({a:+.0f}..{z:+.0f})" for j, f, n, t, a, z in
                 zip(joints, full, near, np.rad2deg(tw.numpy()), lo, hi)]
        print(f"  joint coverage  {name.split('/')[0]}: rotation / swing to the nearest corpus pose, "
              f"degrees / twist (corpus 1-99 %): " + ", ".join(cells))


def _body_on_truth(body, priors, gt: np.ndarray) -> dict:
    """The body fitted to the ground-truth 3D limb joints ``gt (17, 3)`` (camera metres): Adam on
    pose, orientation and translation, mean shape, a weak GMM pull; ``{pose, shape,
    global_orient, transl}`` with a batch of 1."""
    from smplify.fitting.init import yaw_rotvec
    from smplify.fitting.terms import mean_pose

    g = torch.tensor(gt, dtype=torch.float32)
    pose = mean_pose(body)[None].clone().requires_grad_(True)
    go = yaw_rotvec(0.0)[None].clone().requires_grad_(True)
    tr = g[0:1].clone().requires_grad_(True)
    shape = body.zero_params(1)["shape"]
    opt = torch.optim.Adam([pose, go, tr], lr=0.03)
    for _ in range(600):
        opt.zero_grad()
        k = body(pose, shape, go, tr, layout="h36m17").keypoints[0]
        e = ((k[LIMBS] - g[LIMBS]) ** 2).sum() + 1e-3 * priors.terms["pose_prior"].prior(pose).sum()
        e.backward()
        opt.step()
    return {"pose": pose.detach(), "shape": shape, "global_orient": go.detach(), "transl": tr.detach()}


def _truth_start(body, kp, cam, cfg, gt: np.ndarray) -> tuple[float, float]:
    """Refit only the last stage on the 2D from the body fitted to the ground-truth 3D
    (:func:`_body_on_truth`; no camera stage, up to 200 iterations), return that fit's energy and
    PA-MPJPE (mm). The winner is refined by the same :func:`_refit_last` before the two are
    compared: the default last stage stops at 30 iterations, where a winner's energy can still
    fall by a fifth."""
    from smplify.fitting.terms import build_priors

    priors = build_priors(body, cfg.priors)
    return _refit_last(body, kp, cam, cfg, priors, _body_on_truth(body, priors, gt), gt)


def _refit_last(body, kp, cam, cfg, priors, init: dict, gt: np.ndarray) -> tuple[float, float]:
    """The last stage (up to 200 iterations) on the 2D from ``init``: ``(energy, PA-MPJPE mm)``."""
    from smplify.fitting.core import fit_batch
    from smplify.fitting.fitter import prepare_problem

    prob = dataclasses.replace(prepare_problem(body, [kp], [cam], cfg, "h36m17", (0.0,)), init=init)
    last = dataclasses.replace(cfg.stages[-1], max_iters=200)
    bf = fit_batch(body, prob, cfg.without_camera(), priors,
                   stages=(last,))
    with torch.no_grad():
        fit3d = body(**bf.params, layout="h36m17").keypoints[0].numpy()
    e = np.linalg.norm(procrustes(fit3d[LIMBS], gt[LIMBS]) - gt[LIMBS], axis=-1).mean() * 1000
    return float(bf.unit_energy[0]), float(e)


def _overlay(res, img, body, path: Path) -> None:
    """The report picture (overlay, side view, keypoints) of one fit, for looking at it."""
    try:
        from smplify.io.options import OutputOptions
        from smplify.io.outputs import write_fit_outputs
    except ImportError:
        print("  (no smplify.io: overlays skipped)")
        return
    out = write_fit_outputs(res, img, path.parent / path.stem, body=body,
                            options=OutputOptions(views=("report",), mesh_formats=(), write_npz=False))
    print(f"  -> {out.get('report.png', path.parent / path.stem)}")


if __name__ == "__main__":
    sys.exit(main())
