"""SMPLify-X mode through the real fitter on synthetic anny: fingers, face units, body, time.

    python tests/benchmarks/bench_fit_hands_face.py [--n 24] [--noise 1.5] [--dist 2,3]
        [--layout blazepose33_hands_face468] [--set PATH=VALUE ...] [--skip-body] [--dump NPZ]

Scenes: test-split corpus body poses, random adult shapes (``bench_fit_synthetic``), finger
poses and face units as ``bench_hands_face`` draws them (fingers within the hand prior's
ranges, DIP near 2/3 PIP; a random half of the 20 visible face units at 0 .. 0.8), posed with
``anny-hands-face``; a 1280x960 / 960x1280 camera with a 40-70 degree field of view, the person
``--dist`` metres away, turned up to 45 degrees from the camera (the face in view), +-10
degrees of tilt. The ``--layout`` keypoints (default: what ``BlazePoseDetector(hands=True,
face=True)`` gives) projected with ``--noise`` px of Gaussian noise.

Each scene is fitted by ``smplify.fitting.fitter.fit_people`` twice, alternately:

- **body+hands+face**: all the keypoints on ``anny-hands-face`` (SMPLify-X mode: the body's
  search on ``anny``, then the hands and face stages);
- **body-only**: the same people's body keypoints only, on ``anny`` (the default fit).

Prints: finger joint angle error (geodesic, the 30 finger joints of both hands, median over
joints and people, degrees) against the truth and against flat fingers (what a body-only fit
has); the face's size in px; face-unit Pearson r per visible unit (over the people) and their mean; body PA-MPJPE of
both fits (``coco17_feet`` points, mm); the 2D error of the hand and face points (median px);
seconds per fit of each and their median ratio (pairs fitted back to back). ``--dump``: the
fitted and true poses, shapes, orientations, translations and cameras per person, for per-joint
and per-person analysis (docs/tuning.md, hands and face).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_fit_synthetic import procrustes, sample_shapes  # noqa: E402
from bench_hands_face import VISIBLE_UNITS, face_r, finger_error_deg, random_face_units, random_fingers  # noqa: E402


def make_scenes(hf, prior, n: int, seed: int, dist: tuple[float, float], layout: str) -> dict:
    """``n`` scenes (see the module doc): truth and noise-free pixels of ``layout``."""
    import roma

    from smplify.camera import Camera, project_points
    from smplify.fitting.init import yaw_rotvec
    from smplify.priors.corpus import load_corpus

    rng = np.random.default_rng(seed)
    g = torch.Generator().manual_seed(seed)
    poses = load_corpus("test")
    pose = torch.zeros(n, hf.num_pose_joints, 3)
    pose[:, :30] = torch.as_tensor(poses[rng.choice(len(poses), n, replace=False)])
    pose[:, prior.rows] = random_fingers(prior, n, g)
    fu = random_face_units(hf, n, g)
    shape = torch.as_tensor(sample_shapes(rng, n, hf.num_shape))
    yaw = torch.as_tensor(rng.uniform(-1, 1, n) * math.radians(45), dtype=torch.float32)
    tilt = torch.as_tensor(rng.uniform(-1, 1, (n, 3)) * np.radians(10) * np.array([1, 0, 1]), dtype=torch.float32)
    go = roma.rotmat_to_rotvec(roma.rotvec_to_rotmat(tilt) @ roma.rotvec_to_rotmat(yaw_rotvec(yaw)))
    cams, trs = [], []
    for _ in range(n):
        W, H = (1280, 960) if rng.uniform() < 0.5 else (960, 1280)
        cam = Camera.from_fov(W, H, float(rng.uniform(40, 70)))
        z = float(rng.uniform(*dist))
        u, v = rng.uniform(0.4, 0.6) * W, rng.uniform(0.4, 0.6) * H
        trs.append([(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z])
        cams.append(cam)
    transl = torch.tensor(trs, dtype=torch.float32)
    with torch.no_grad():
        out = hf(pose, shape, go, transl, layout=layout, face_units=fu)
        body = hf(pose, shape, go, transl, layout="coco17_feet")
    K = torch.stack([c.K_tensor() for c in cams])
    return {"pose": pose, "shape": shape, "face_units": fu, "orient": go, "transl": transl, "cams": cams, "layout": layout,
            "xy": project_points(out.keypoints, K).numpy(), "xyz": body.keypoints.numpy(),
            "valid": out.keypoint_valid.numpy().astype(bool), "rng": rng}


def _body_joints(anny, p) -> np.ndarray:
    """``(17+6, 3)`` ``coco17_feet`` points of a fit on ``anny``'s body bones (its first 30 pose rows)."""
    with torch.no_grad():
        t = lambda a: torch.as_tensor(a)[None]  # noqa: E731
        out = anny(t(p.pose[:30]), t(p.shape), t(p.global_orient), t(p.transl), layout="coco17_feet")
    return out.keypoints[0].numpy()


def run(args) -> None:
    from smplify.body import load_body_model
    from smplify.fitting.config import FitConfig, apply_overrides
    from smplify.fitting.fitter import fit_people
    from smplify.fitting.hands_face import body_layout
    from smplify.fitting.init import part_classes
    from smplify.keypoints import Keypoints2D, convert_layout, get_layout
    from smplify.priors.hand_prior import HandPrior

    torch.set_num_threads(1)
    anny, hf = load_body_model("anny"), load_body_model("anny-hands-face")
    prior = HandPrior(hf)
    sc = make_scenes(hf, prior, args.n, args.seed, args.dist, args.layout)
    cfg = apply_overrides(FitConfig(), args.set)
    bl = body_layout(anny, args.layout)
    cls = part_classes(get_layout(args.layout).joints)
    fit_rest = []
    fit_pose, fit_fu, pa, pa_body, e_hand, e_face, t_full, t_body = [], [], [], [], [], [], [], []
    face_px = [np.ptp(sc["xy"][i][cls == 2], axis=0).max() for i in range(args.n)] if (cls == 2).any() else [np.nan]
    models = set()
    for i in range(args.n):
        xy = (sc["xy"][i] + sc["rng"].normal(0, args.noise, sc["xy"][i].shape)).astype(np.float32)
        conf = sc["valid"].astype(np.float32)
        full = Keypoints2D(args.layout, xy, conf)
        bxy, bconf = convert_layout(xy, conf, args.layout, bl)
        body_kp = Keypoints2D(bl, bxy.astype(np.float32), bconf.astype(np.float32))
        order = (0, 1) if i % 2 == 0 else (1, 0)
        for which in (order if not args.skip_body else (0,)):
            t0 = time.perf_counter()
            res = fit_people(hf, [full], sc["cams"][i], cfg) if which == 0 else fit_people(anny, [body_kp], sc["cams"][i], cfg)
            (t_full if which == 0 else t_body).append(time.perf_counter() - t0)
            p = res.people[0]
            gt = sc["xyz"][i]
            err = np.linalg.norm(procrustes(_body_joints(anny, p), gt) - gt, axis=-1).mean() * 1000
            if args.skip_body:
                pa_body.append(np.nan); t_body.append(np.nan)
            if which == 1:
                pa_body.append(err)
                continue
            models.add(res.body_model)
            pa.append(err)
            pose = np.zeros((hf.num_pose_joints, 3), np.float32)
            pose[:len(p.pose)] = p.pose
            fit_pose.append(pose)
            fit_rest.append((p.shape, p.global_orient, p.transl))
            fit_fu.append(p.face_units if p.face_units is not None else np.zeros(len(hf.face_unit_names)))
            d = np.linalg.norm(p.keypoints2d_fit - sc["xy"][i], axis=-1)
            e_hand.append(np.median(d[cls == 1]) if (cls == 1).any() else np.nan)
            e_face.append(np.median(d[cls == 2]) if (cls == 2).any() else np.nan)
        print(f"  {i + 1}/{args.n}: body+hands+face {t_full[-1]:.2f} s, body-only {t_body[-1]:.2f} s, "
              f"PA {pa[-1]:.1f} / {pa_body[-1]:.1f} mm", flush=True)
    pose = torch.as_tensor(np.stack(fit_pose))
    fu = torch.as_tensor(np.stack(fit_fu))
    fe = finger_error_deg(prior, pose, sc["pose"])
    flat = finger_error_deg(prior, torch.zeros_like(pose), sc["pose"])
    rs = face_r(hf, fu, sc["face_units"])
    ratio = statistics.median(a / b for a, b in zip(t_full, t_body))
    if args.dump:
        np.savez(args.dump, fit_pose=pose.numpy(), true_pose=sc["pose"].numpy(), orient=sc["orient"].numpy(),
                 transl=sc["transl"].numpy(), shape=sc["shape"].numpy(), xy=sc["xy"],
                 fit_shape=np.stack([r[0] for r in fit_rest]), fit_orient=np.stack([r[1] for r in fit_rest]),
                 fit_transl=np.stack([r[2] for r in fit_rest]), K=np.stack([c.K_tensor().numpy() for c in sc["cams"]]), valid=sc["valid"], pa=np.array(pa))
    print(f"{args.n} people, {args.layout}, noise {args.noise} px, {args.dist[0]}-{args.dist[1]} m; "
          f"fitted by {', '.join(sorted(models))}; settings {args.set or 'default'}")
    print(f"face size (larger side of its points' box), median {np.median(face_px):.0f} px "
          f"({np.min(face_px):.0f}-{np.max(face_px):.0f})")
    print(f"finger angle error, median: {fe:.1f} deg (flat fingers: {flat:.1f} deg)")
    print(f"face-unit r, mean of {len(rs)}: {np.mean(list(rs.values())):.3f}; "
          + ", ".join(f"{u} {v:.2f}" for u, v in rs.items()))
    print(f"body PA-MPJPE (coco17_feet): body+hands+face {np.mean(pa):.1f} mm (median {np.median(pa):.1f}), "
          f"body-only {np.mean(pa_body):.1f} mm (median {np.median(pa_body):.1f})")
    print(f"2D error, median px: hands {np.nanmedian(e_hand):.2f}, face {np.nanmedian(e_face):.2f}")
    print(f"seconds per fit, median: body+hands+face {np.median(t_full):.3f}, body-only {np.median(t_body):.3f}; "
          f"ratio per pair, median x{ratio:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=1.5)
    ap.add_argument("--dist", type=lambda s: tuple(float(v) for v in s.split(",")), default=(2.0, 3.0),
                    help="camera distance range, metres (lo,hi)")
    ap.add_argument("--layout", default="blazepose33_hands_face468")
    ap.add_argument("--skip-body", action="store_true", help="fit only body+hands+face (no body-only figures)")
    ap.add_argument("--dump", default=None, metavar="NPZ",
                    help="save the fitted and true poses per person (for per-joint analysis)")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="FitConfig override (both fits)")
    run(ap.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
