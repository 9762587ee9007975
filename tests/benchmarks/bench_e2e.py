"""End to end, beside the peer: the bundled detector + the fit, and MediaPipe's world landmarks.

    /tmp/bp/mpvenv/bin/python tests/benchmarks/mediapipe_world.py --out /tmp/bp/mp_world.npz
    python tests/benchmarks/bench_e2e.py --mediapipe /tmp/bp/mp_world.npz [--cue-weights 0,10] [--set P=V]

Human3.6M (the 4 shared frames, true intrinsics, the detector's 2D undistorted as
``bench_fit_h36m.py`` does): per frame and on average, PA-MPJPE and MPJPE (mm, the 12 limb
joints; MPJPE with the mid-hips aligned), the root (mid-hip) position error (mm) and its depth
error (% of the distance), and the fraction of limb bones (upper and lower arms and legs) flipped
in depth (a bone whose true end-to-end depth difference exceeds a quarter of its length,
fitted with the other sign). MediaPipe's world landmarks have no position (mid-hip origin): its
rows give the root-free figures only. ``--cue-weights`` fits once per weight of the
``bone_directions`` term (the BlazePose 3D cue; 0 = off); ``--gt2d`` adds ground-truth 2D fits
with the detector's 3D cue (``--jitter N`` of them per weight).

COCO / MPII (``--photos``): the detector's and the fit's 2D error against the annotations
(median px, and in % of the person's box height) on the shared photos' people the detector
finds (matched by box overlap). ``--clip N``: the shared pose2sim single-person clip fitted
frame by frame on every N-th frame; with no 3D truth there, the limbs' depth signs are compared
with the clip's sequence fit (``smplify`` on the whole video, cached in ``--cache``), the
better-constrained reference, and MediaPipe's likewise.

Evaluation-only data (``../shared``): never commit its images or renders of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import pickle
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_fit_h36m import DATA, JITTER_PX, LIMBS, procrustes, undistort  # noqa: E402

#: h36m17 bones (index pairs) whose depth sign is compared: upper arms, forearms, thighs, shins.
LIMB_BONES = [(11, 12), (12, 13), (14, 15), (15, 16), (4, 5), (5, 6), (1, 2), (2, 3)]
#: the same joints' names (blazepose33 / h36m17 share them)
H36M_NAMES = ("pelvis", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
              "spine", "thorax", "neck_nose", "head_top", "left_shoulder", "left_elbow", "left_wrist",
              "right_shoulder", "right_elbow", "right_wrist")


def flips(fit: np.ndarray, gt: np.ndarray, bones=LIMB_BONES, min_frac: float = 0.25) -> tuple[int, int]:
    """``(flipped, counted)`` limb bones of ``fit`` (K, 3) against ``gt`` (K, 3), camera axes."""
    n = f = 0
    for a, b in bones:
        g, q = gt[b] - gt[a], fit[b] - fit[a]
        if abs(g[2]) > min_frac * np.linalg.norm(g):
            n += 1
            f += int(np.sign(g[2]) != np.sign(q[2]))
    return f, n


def metrics(fit: np.ndarray, gt: np.ndarray, absolute: bool) -> dict:
    """PA-MPJPE, MPJPE (mid-hip aligned), root error (mm), depth error (%), flips of one frame."""
    L = LIMBS
    pa = np.linalg.norm(procrustes(fit[L], gt[L]) - gt[L], axis=-1).mean() * 1000
    rf, rg = 0.5 * (fit[1] + fit[4]), 0.5 * (gt[1] + gt[4])
    mp = np.linalg.norm((fit[L] - rf) - (gt[L] - rg), axis=-1).mean() * 1000
    f, n = flips(fit, gt)
    out = {"pa": pa, "mpjpe": mp, "flipped": f, "bones": n}
    if absolute:
        out["root_mm"] = float(np.linalg.norm(rf - rg) * 1000)
        out["depth_pct"] = float(abs(rf[2] - rg[2]) / rg[2] * 100)
    return out


def _h36m_frames():
    d = np.load(DATA / "test_h36m_body3d.npz")
    cams = pickle.load(open(DATA / "cameras.pkl", "rb"))
    from smplify.camera import Camera

    for i, name in enumerate(d["imgname"]):
        subj, rest = name.split("/")[0], name.split("/")[1]
        c = cams[(subj, rest.split(".")[1])]
        img = cv2.imread(str(DATA / name))
        H, W = img.shape[:2]
        cam = Camera(float(c["f"][0, 0]), float(c["f"][1, 0]), float(c["c"][0, 0]), float(c["c"][1, 0]), W, H)
        yield i, name, img, cam, c, d["part"][i].copy(), d["S"][i][:, :3]


def _config(args, weight: float):
    import smplify.fitting.config as fc
    from smplify.fitting.config import FitConfig, apply_overrides

    fc.DEFAULT_WEIGHTS["bone_directions"] = weight  # the camera stage reads it when it runs
    cfg = FitConfig()
    cfg = cfg.replace(stages=tuple(s.with_weights(bone_directions=weight) for s in cfg.stages))
    return apply_overrides(cfg, args.set)


def _summary(label: str, rows: list[dict]) -> None:
    if not rows:
        return
    f = sum(r["flipped"] for r in rows) / max(sum(r["bones"] for r in rows), 1)
    line = f"{label:<24} PA-MPJPE {np.mean([r['pa'] for r in rows]):6.1f}  MPJPE {np.mean([r['mpjpe'] for r in rows]):6.1f}"
    if "root_mm" in rows[0]:
        line += (f"  root {np.mean([r['root_mm'] for r in rows]):6.0f} mm  depth median "
                 f"{np.median([r['depth_pct'] for r in rows]):5.1f} % (mean {np.mean([r['depth_pct'] for r in rows]):5.1f})")
    print(line + f"  flipped {100 * f:4.1f} % of {sum(r['bones'] for r in rows)} limb bones  (n={len(rows)})")


def h36m(args, body) -> None:
    from smplify.api import fit_keypoints
    from smplify.detectors.registry import create_detector
    from smplify.keypoints import Keypoints2D

    det = create_detector("blazepose", **_tta(args))
    mp = dict(np.load(args.mediapipe)) if args.mediapipe else {}
    frames = list(_h36m_frames())
    people = {}
    mp_rows = []
    for i, name, img, cam, c, part, gt in frames:
        found = det.detect(img, image_path=str(DATA / name))
        kp = found[0]
        people[i] = Keypoints2D(kp.layout, undistort(np.asarray(kp.xy, np.float64), c), kp.conf, bbox=kp.bbox,
                                score=kp.score, points3d=kp.points3d)
        m = mp.get(Path(name).name)
        if m is not None:
            from smplify.keypoints import convert_layout

            xyz, _ = convert_layout(m[:, :3], m[:, 5], "blazepose33", "h36m17")
            r = metrics(xyz, gt, absolute=False)
            mp_rows.append(r)
            print(f"  mediapipe world  {name.split('/')[0]:<4} PA {r['pa']:6.1f}  MPJPE {r['mpjpe']:6.1f}  "
                  f"flipped {r['flipped']}/{r['bones']}")
    allrows: dict = {}
    for w in args.cue_weights:
        cfg = _config(args, w)
        runs = [("detector", s) for s in range(0, args.jitter + 1)]
        runs += [(lab, s) for lab in ("GT 2D", "GT 2D + cue") for s in range(0, args.jitter + 1)] if args.gt2d else []
        for label, seed in runs:
            rows = []
            for i, name, img, cam, c, part, gt in frames:
                if label == "detector":
                    kp = people[i]
                    if seed:
                        noise = np.random.default_rng(1000 * seed + i).normal(0, JITTER_PX, kp.xy.shape)
                        kp = dataclasses.replace(kp, xy=kp.xy + noise)
                else:
                    part = part.copy()
                    if seed:
                        part[:, :2] += np.random.default_rng(1000 * seed + i).normal(0, JITTER_PX, part[:, :2].shape)
                    kp = Keypoints2D("h36m17", undistort(part[:, :2], c), part[:, 2])
                    if label.endswith("cue"):
                        kp = kp.with_points3d(people[i].points3d)
                t0 = time.perf_counter()
                res = fit_keypoints([kp], cam, model=body, config=cfg)
                dt = time.perf_counter() - t0
                p = res.people[0]
                with torch.no_grad():
                    fit = body(**{k: torch.as_tensor(v)[None] for k, v in p.params().items()},
                               layout="h36m17").keypoints[0].numpy()
                r = metrics(fit, gt, absolute=True)
                rows.append(r)
                if (label == "detector" and not seed) or args.verbose:
                    print(f"  w={w:<5g} {label:<12} {name.split('/')[0]:<4} PA {r['pa']:6.1f}  MPJPE {r['mpjpe']:6.1f}  "
                          f"root {r['root_mm']:5.0f} mm  depth {r['depth_pct']:5.1f} %  flipped "
                          f"{r['flipped']}/{r['bones']}  {dt:.1f} s")
            _summary(f"w={w:g} {label}{f' j{seed}' if seed else ''}", rows)
            allrows.setdefault((w, label), []).extend(rows)
        for (w2, label), rows in allrows.items():
            if w2 == w and args.jitter:
                _summary(f"w={w:g} {label} all {args.jitter + 1}", rows)
    _summary("mediapipe world", mp_rows)


def _tta(args) -> dict:
    return {} if args.tta is None else {"tta": args.tta}


#: coco17 limb bones (upper and lower arms and legs) for the clip's depth signs
COCO_LIMBS = [(5, 7), (7, 9), (6, 8), (8, 10), (11, 13), (13, 15), (12, 14), (14, 16)]


def clip(args, body) -> None:
    """Every ``args.clip``-th frame of the pose2sim single-person clip fitted alone, with and
    without the cue; the limbs' depth signs against the clip's sequence fit."""
    import tempfile

    from bench_video import CLIPS, CachedDetector, detect_all
    from smplify.camera import Camera
    from smplify.fitting.fitter import fit_people
    from smplify.keypoints import convert_layout
    from smplify.video.run import fit_video

    path, _ = CLIPS["single"]
    if not path.exists():
        print(f"clip: {path} not found, skipped")
        return
    people, _ = detect_all(path, 1, args.cache, **_tta(args))
    cap = cv2.VideoCapture(str(path))
    W, H = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    cap.release()
    cam = Camera.from_fov(W, H)
    ref_file = args.cache / "pose2sim_single_sequence.npz"
    if not ref_file.exists():
        with tempfile.TemporaryDirectory() as td:
            fit_video(path, Path(td), detector=CachedDetector(people), model=body, config=_config(args, 0.0),
                      overlay=False, progress=False)
            z = np.load(sorted(Path(td).glob("track_*.npz"))[0])
            np.savez(ref_file, frame_index=z["frame_index"], xyz=z["keypoints3d_coco17"], detected=z["detected"])
    z = np.load(ref_file)
    ref = {int(f): x for f, x, d in zip(z["frame_index"], z["xyz"], z["detected"]) if d}
    frames = [f for f in range(0, len(people), args.clip) if people[f] and f in ref]
    mp = dict(np.load(args.mediapipe)) if args.mediapipe else {}
    mp_f = mp_n = 0
    for f in frames:
        m = mp.get(f"pose2sim_single_{f:04d}")
        if m is not None:
            xyz, _ = convert_layout(m[:, :3], m[:, 5], "blazepose33", "coco17")
            a, b = flips(xyz, ref[f], COCO_LIMBS)
            mp_f, mp_n = mp_f + a, mp_n + b
    for w in args.cue_weights + ([0.0] if 0.0 not in args.cue_weights else []):
        cfg = _config(args, w)
        nf = nb = 0
        for f in frames:
            p = fit_people(body, people[f][:1], cam, cfg).people[0]
            if p.ok:
                a, b = flips(p.keypoints3d_coco17, ref[f], COCO_LIMBS)
                nf, nb = nf + a, nb + b
        print(f"clip w={w:<5g} per-frame fits of {len(frames)} frames: {nf}/{nb} limb bones ({100 * nf / max(nb, 1):.1f} %) "
              "with the other depth sign than the sequence fit")
    if mp_n:
        print(f"clip mediapipe world: {mp_f}/{mp_n} limb bones ({100 * mp_f / mp_n:.1f} %) with the other depth sign")


def photos(args, body) -> None:
    """The shared COCO and MPII photos: each annotated person matched to a detection (OKS,
    Hungarian, as bench_detector.py does); the detector's and the fit's 2D error on the labelled
    joints (median px, and median % of the person's box height)."""
    from scipy.optimize import linear_sum_assignment

    from bench_detector import COCO_SIGMAS, MPII_LIMBS, _mpii_sigmas, load_coco, load_mpii, oks, to_eval_layout
    from smplify.api import fit_keypoints
    from smplify.camera import resolve_camera
    from smplify.detectors.registry import create_detector
    from smplify.keypoints import get_layout

    data = DATA.parent / "images"
    if not (data / "coco" / "test_coco.json").is_file():
        print("photos: not found, skipped")
        return
    det = create_detector("blazepose", **_tta(args))
    coco_names = get_layout("coco17").joints
    cfg = _config(args, args.cue_weights[0])
    for tag, items, names, sig in (("COCO", load_coco(data / "coco"), coco_names, COCO_SIGMAS),
                                   ("MPII", load_mpii(data / "mpii"), MPII_LIMBS, _mpii_sigmas())):
        d_px, f_px, d_pc, f_pc, missed = [], [], [], [], 0
        for path, gts in items:
            img = cv2.imread(str(path))
            people = det.detect(img, image_path=str(path))
            preds = [to_eval_layout(p, names) for p in people]
            if not preds:
                missed += len(gts)
                continue
            cost = np.array([[1.0 - oks(pr, g["xy"], g["v"] > 0, g["area"], sig) for pr in preds] for g in gts])
            rows, cols = linear_sum_assignment(cost)
            res = fit_keypoints(people, resolve_camera(img.shape[1], img.shape[0])[0], model=body, config=cfg)
            for r, c in zip(rows, cols):
                if cost[r, c] >= 1.0 or not res.people[c].ok:
                    missed += 1
                    continue
                g, lab = gts[r], gts[r]["v"] > 0
                lay = get_layout(people[c].layout)  # keypoints2d_fit is in the input's layout
                fit_xy = np.stack([res.people[c].keypoints2d_fit[lay.index(n)] for n in names])
                for xy, px, pc in ((preds[c], d_px, d_pc), (fit_xy, f_px, f_pc)):
                    e = np.linalg.norm(xy - g["xy"], axis=1)[lab]
                    px += e.tolist()
                    pc.append(float(np.median(e)) / max(g["box_h"], 1.0) * 100)
            missed += len(gts) - len(rows)
        print(f"{tag}: {len(d_pc)} people matched ({missed} missed); 2D error against the annotations: detector "
              f"{np.median(d_px):5.1f} px ({np.median(d_pc):4.1f} % of the box), fit {np.median(f_px):5.1f} px "
              f"({np.median(f_pc):4.1f} %)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mediapipe", type=Path, default=None, help="mediapipe_world.py's output")
    ap.add_argument("--cue-weights", default=None, help="comma-separated bone_directions weights (default: the shipped)")
    ap.add_argument("--gt2d", action="store_true", help="also fit the ground-truth 2D with the detector's 3D cue")
    ap.add_argument("--jitter", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--clip", type=int, default=0, metavar="N", help="also fit every N-th frame of the pose2sim clip")
    ap.add_argument("--tta", default=None, help="the bundled detector's tta (none, second, flip, flip+second; "
                    "default: the detector's); the clip's detections are cached per setting")
    ap.add_argument("--no-h36m", action="store_true", help="skip the Human3.6M frames")
    ap.add_argument("--photos", action="store_true", help="also the COCO / MPII photos' 2D error")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "smplify_bench_e2e")
    args = ap.parse_args(argv)
    if not (DATA / "test_h36m_body3d.npz").exists():
        print(f"skipped: {DATA} not found")
        return 0
    torch.set_num_threads(1)
    from smplify.body.registry import load_body_model
    from smplify.fitting.config import DEFAULT_WEIGHTS

    shipped = DEFAULT_WEIGHTS.get("bone_directions", 0.0)
    args.cue_weights = [float(x) for x in args.cue_weights.split(",")] if args.cue_weights else [shipped]
    body = load_body_model("anny")
    print(f"end to end: bundled BlazePose + fit vs MediaPipe world landmarks ({time.strftime('%Y-%m-%d')})")
    if not args.no_h36m:
        h36m(args, body)
    if args.photos:
        photos(args, body)
    if args.clip:
        clip(args, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
