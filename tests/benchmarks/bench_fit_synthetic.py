"""Synthetic accuracy benchmark of the fitter (issue 5 acceptance).

Data: test-split poses of the priors' corpus (CMU mocap retargeted to anny), random adult anny
phenotypes (``--local-changes-sd`` also varies anny's 9 skeleton lengths and widths), random
cameras (2-8 m away, 40-70 degree field of view across the longer side of a
1280x960 or 960x1280 image, any yaw, +-10 degree tilt), COCO-17+feet keypoints projected with
0/2/5 px Gaussian noise and 10 % of the keypoints dropped; fitted with the true focal length.

Prints per setting: MPJPE (mm, root = mid-hip aligned), PA-MPJPE (mm, similarity Procrustes), the
2D error (median px between the fit's reprojection and the noise-free keypoints), the fraction
of facing errors (> 90 degrees), the oracle facing-error fraction (best hypothesis), and seconds
per fit (each image fitted alone, all hypotheses in one batch).

    python tests/benchmarks/bench_fit_synthetic.py            # default: 50 fits per setting
    python tests/benchmarks/bench_fit_synthetic.py --n 200 --settings default,l2 --noise 2
    python tests/benchmarks/bench_fit_synthetic.py --noise 2 --settings default,held_local_changes --local-changes-sd 0.3
    python tests/benchmarks/bench_fit_synthetic.py --noise 2 --settings default,no_gravity --roll 90 --n 20

``--roll DEG`` turns every body by DEG in the image plane on top of its tilt (people lying across
the image: what the gravity prior must leave alone). ``--split val`` draws the poses from the
corpus' validation split instead (a figure to choose priors by without the test poses);
``--priors-dir DIR`` fits with the prior files in DIR on top of the shipped ones (as
``bench_fit_h36m.py --priors-dir``); ``--json PATH`` writes each setting's figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import re
import time
from pathlib import Path

import numpy as np
import torch

SETTINGS = ("default", "no_pose_prior", "l2", "gmm", "vae", "vae_latent", "no_capsules", "no_gravity",
            "one_hypothesis", "no_retrieval", "limb_flips", "depth_search", "no_depth_search",
            "held_local_changes")


def make_config(name: str):
    from smplify.fitting.config import FitConfig, HypothesesConfig

    cfg = FitConfig()
    pri = cfg.priors
    if name == "default":
        return cfg
    if name == "no_pose_prior":
        return cfg.replace(priors=dataclasses.replace(pri, pose_prior="none"))
    if name in ("l2", "gmm", "vae"):
        return cfg.replace(priors=dataclasses.replace(pri, pose_prior=name))
    if name == "vae_latent":
        return cfg.replace(priors=dataclasses.replace(pri, pose_prior="vae", pose_space="vae_latent"))
    if name == "no_capsules":
        return cfg.replace(priors=dataclasses.replace(pri, capsules=False))
    if name == "no_gravity":
        return cfg.replace(priors=dataclasses.replace(pri, gravity=False))
    if name == "one_hypothesis":
        return cfg.replace(hypotheses=HypothesesConfig(yaws_deg=(0.0,), keep_yaws=1, pose_inits=1, retrieved=0))
    if name == "no_retrieval":
        return cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, retrieved=0))
    if name == "limb_flips":
        return cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, limb_flips=True, final_flips=0))
    if name == "depth_search":  # the previous default: the limb depth search after stage 2
        return cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, depth_search=8, final_flips=0))
    if name == "no_depth_search":  # neither limb depth search
        return cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, depth_search=0, final_flips=0))
    if name.startswith("set:"):  # the default with FitConfig overrides, "+"-separated
        from smplify.fitting.config import apply_overrides

        return apply_overrides(cfg, name[4:].split("+"))
    if name == "held_local_changes":  # anny's 9 skeleton lengths and widths held at 0 (fitted by default)
        from smplify.body.anny_model import LOCAL_NAMES

        return cfg.replace(fixed_shape=LOCAL_NAMES)
    raise SystemExit(f"unknown setting {name!r}; choose from {', '.join(SETTINGS)}")


def sample_shapes(rng: np.random.Generator, n: int, num_shape: int = 15,
                  prop_rng: np.random.Generator | None = None, prop_sd: float = 0.0) -> np.ndarray:
    """Adult anny shapes: gender any, age young adult..old, the other phenotypes mid-range; the
    9 local changes (``num_shape`` 15) normal with sd ``prop_sd``, clipped to [-1, 1], drawn
    from ``prop_rng`` (default ``rng``)."""
    s = np.zeros((n, num_shape), np.float32)
    s[:, 0] = rng.uniform(0, 1, n)        # gender
    s[:, 1] = rng.uniform(0.55, 0.95, n)  # age (2/3 = young adult)
    s[:, 2:5] = rng.uniform(0.2, 0.8, (n, 3))  # muscle, weight, height
    s[:, 5] = rng.uniform(0.3, 0.7, n)    # proportions
    s[:, 6:] = np.clip((prop_rng or rng).normal(0, prop_sd, (n, num_shape - 6)), -1, 1)
    return s


def make_scenes(body, n: int, seed: int, prop_sd: float = 0.0, roll_deg: float = 0.0, split: str = "test"):
    """``n`` synthetic scenes: GT params, cameras, noise-free 2D and GT 3D coco17_feet; poses from
    the corpus' ``split``; every body turned by ``roll_deg`` about the camera's axis (the other
    draws are unchanged)."""
    import roma

    from smplify.camera import Camera, project_points
    from smplify.fitting.init import yaw_rotvec
    from smplify.priors.corpus import load_corpus

    rng = np.random.default_rng(seed)
    poses = load_corpus(split)
    pose = torch.as_tensor(poses[rng.choice(len(poses), n, replace=False)])
    # local changes from their own stream: the other draws (poses, cameras) stay those of earlier runs
    shape = torch.as_tensor(sample_shapes(rng, n, body.num_shape, np.random.default_rng(seed + 10_000), prop_sd))
    yaw = torch.as_tensor(rng.uniform(0, 2 * math.pi, n), dtype=torch.float32)
    tilt = torch.as_tensor(rng.uniform(-1, 1, (n, 3)) * np.radians(10) * np.array([1, 0, 1]), dtype=torch.float32)
    roll = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, math.radians(roll_deg)]))
    go = roma.rotmat_to_rotvec(roll @ roma.rotvec_to_rotmat(tilt) @ roma.rotvec_to_rotmat(yaw_rotvec(yaw)))
    cams, trs = [], []
    for i in range(n):
        W, H = (1280, 960) if rng.uniform() < 0.5 else (960, 1280)
        cam = Camera.from_fov(W, H, float(rng.uniform(40, 70)))
        z = float(rng.uniform(2, 8))
        # body centre anywhere in the central part of the image
        u = rng.uniform(0.35, 0.65) * W
        v = rng.uniform(0.4, 0.6) * H
        trs.append([(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z])
        cams.append(cam)
    transl = torch.tensor(trs, dtype=torch.float32)
    with torch.no_grad():
        out = body(pose, shape, go, transl, layout="coco17_feet")
    K = torch.stack([c.K_tensor() for c in cams])
    xy = project_points(out.keypoints, K).numpy()
    return {"pose": pose, "shape": shape, "global_orient": go, "transl": transl, "cams": cams,
            "xy": xy, "xyz": out.keypoints.numpy(), "rng": rng}


def procrustes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Similarity-align ``a`` ``(K, 3)`` to ``b``; returns the aligned ``a``."""
    ma, mb = a.mean(0), b.mean(0)
    A, B = a - ma, b - mb
    U, S, Vt = np.linalg.svd(A.T @ B)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.diag([1, 1, d])
    R = U @ D @ Vt
    s = (S * np.diag(D)).sum() / (A * A).sum()
    return s * A @ R + mb


def run_setting(body, scenes, name: str, noise: float, threads: int, seed: int):
    from smplify.fitting.fitter import facing_direction, fit_people
    from smplify.keypoints import Keypoints2D

    cfg = make_config(name).replace(threads=threads)
    rng = np.random.default_rng(seed + int(noise * 10))
    n = len(scenes["cams"])
    gt_face = facing_direction(scenes["global_orient"]).numpy()
    mp, pa, e2, fe, fo, secs = [], [], [], [], [], []
    lh, rh = 11, 12
    for i in range(n):
        xy = scenes["xy"][i] + rng.normal(0, noise, scenes["xy"][i].shape)
        conf = np.ones(len(xy), np.float32)
        conf[rng.uniform(size=len(xy)) < 0.10] = 0.0
        kp = Keypoints2D("coco17_feet", xy.astype(np.float32), conf)
        t0 = time.perf_counter()
        diag: dict = {}
        res = fit_people(body, [kp], scenes["cams"][i], cfg, diagnostics=diag)
        secs.append(time.perf_counter() - t0)
        p = res.people[0]
        if not p.ok:
            continue
        gt = scenes["xyz"][i]
        fit = p.keypoints3d
        rg, rf = 0.5 * (gt[lh] + gt[rh]), 0.5 * (fit[lh] + fit[rh])
        mp.append(np.linalg.norm((fit - rf) - (gt - rg), axis=-1).mean() * 1000)
        pa.append(np.linalg.norm(procrustes(fit, gt) - gt, axis=-1).mean() * 1000)
        e2.append(np.median(np.linalg.norm(p.keypoints2d_fit - scenes["xy"][i], axis=-1)))
        f = facing_direction(torch.as_tensor(p.global_orient)[None])[0].numpy()
        fe.append(float(f @ gt_face[i]) < 0)
        if 0 in diag:
            fo.append(bool((diag[0]["hyp_facing"] @ gt_face[i] < 0).all()))
    return {"n": len(mp), "mpjpe": np.mean(mp), "mpjpe_med": np.median(mp), "pa": np.mean(pa),
            "pa_med": np.median(pa), "pa_p90": np.percentile(pa, 90), "px": np.mean(e2),
            "facing": np.mean(fe), "oracle": np.mean(fo) if fo else float("nan"),
            "s": np.median(secs), "status": None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=50, help="fits per setting (default 50)")
    ap.add_argument("--noise", default="0,2,5", help="noise levels in px for the default setting")
    ap.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated settings (ablations at 2 px); also 'set:PATH=V+PATH=V' (the default "
                    "with FitConfig overrides, e.g. set:hypotheses.last_stage_keep=2+stages.3.max_iters=20)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--local-changes-sd", type=float, default=0.0,
                    help="sd of the true bodies' 9 local changes (skeleton lengths and widths, in [-1, 1]); "
                         "default 0: anny's default skeleton, where the fit starts them (and holds them "
                         "with the setting held_local_changes)")
    ap.add_argument("--roll", type=float, default=0.0, metavar="DEG",
                    help="turn every body by DEG in the image plane (90: lying across the image)")
    ap.add_argument("--split", choices=("test", "val"), default="test",
                    help="corpus split the poses come from (default test; val to choose priors by)")
    ap.add_argument("--priors-dir", type=Path, default=None, metavar="DIR",
                    help="fit with the prior files in DIR on top of the shipped ones")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the figures here")
    args = ap.parse_args(argv)
    if args.priors_dir is not None:
        from bench_fit_h36m import use_priors_dir

        use_priors_dir(args.priors_dir)
        print(f"priors: the files of {args.priors_dir}, the rest shipped")
    torch.set_num_threads(args.threads)
    from smplify.body.registry import load_body_model
    from smplify.fitting.terms import build_priors

    body = load_body_model("anny")
    scenes = make_scenes(body, args.n, args.seed, args.local_changes_sd, args.roll, args.split)
    noises = [float(x) for x in args.noise.split(",") if x]
    # commas inside a "set:" value (tuples such as stage_keep=0,0,0,1) are followed by a digit
    settings = [s for s in re.split(r",(?![\d.-])", args.settings) if s]
    print(f"synthetic benchmark: {args.n} fits per setting ({args.split} poses), seed {args.seed}, "
          f"{args.threads} threads")
    figures = []
    print(f"{'setting':<16}{'noise':>6}{'n':>5}{'MPJPE':>8}{'med':>7}{'PA-MPJPE':>10}{'med':>7}{'p90':>7}"
          f"{'2D px':>7}{'facing>90':>10}{'oracle':>8}{'s/fit':>7}  priors")
    runs = [("default", nz) for nz in noises] if "default" in settings else []
    runs += [(s, 2.0) for s in settings if s != "default"]
    for name, nz in runs:
        cfg = make_config(name)
        try:
            pri = build_priors(body, cfg.priors)
        except Exception as e:  # noqa: BLE001 - report a missing prior and go on
            print(f"{name:<16}{nz:>6.0f}  UNAVAILABLE: {e}")
            continue
        r = run_setting(body, scenes, name, nz, args.threads, args.seed)
        st = ",".join(f"{k}={v.split(' ')[0]}" for k, v in pri.status.items())
        print(f"{name:<16}{nz:>6.0f}{r['n']:>5}{r['mpjpe']:>8.1f}{r['mpjpe_med']:>7.1f}{r['pa']:>10.1f}"
              f"{r['pa_med']:>7.1f}{r['pa_p90']:>7.1f}{r['px']:>7.2f}{r['facing'] * 100:>9.1f}%"
              f"{r['oracle'] * 100:>7.1f}%{r['s']:>7.2f}  {st}", flush=True)
        figures.append({"setting": name, "noise_px": nz, **{k: float(v) for k, v in r.items() if k != "status"}})
    if args.json is not None:
        args.json.write_text(json.dumps({"split": args.split, "n": args.n, "seed": args.seed,
                                         "settings": figures}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
