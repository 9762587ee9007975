"""Body size and depth: synthetic people of known height, fitted with and without it.

    python tests/benchmarks/bench_height.py [--n 30] [--noise 2] [--settings none,height] [--set P=V]

Scenes as ``bench_fit_synthetic.py`` makes them (held-out CMU poses, cameras 2-8 m away at 40-70
degrees FOV, COCO-17+feet with Gaussian noise, 10 % of the points dropped, true focal), but every
body's standing height drawn uniformly from 1.50-1.95 m: random adult phenotypes (any gender,
age young adult to old, muscle, weight and proportions mid-range), the ``height`` phenotype then
set to reach the drawn stature. Settings: ``none`` (nothing known of the size: the priors
decide), ``height`` (each person's true height given, ``Keypoints2D.height``), ``cue`` (a
synthetic 3D cue: the true bone directions turned by 18 degrees at random, BlazePose's median
error on Human3.6M). Prints per setting the median and p90 absolute error of the fitted stature
and of the root's (mid-hip's) depth, in % of the truth, the PA-MPJPE (mm), and the median depth
uncertainty the fit reports (``quality.depth_sd_m``, % of the depth).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fit_synthetic import make_scenes, procrustes  # noqa: E402


def _heights_shapes(body, scenes, rng) -> np.ndarray:
    """Re-shape every scene's body to a stature drawn from U(1.50, 1.95) m; returns the statures."""
    from smplify.body.stature import stature

    n = len(scenes["cams"])
    i = list(body.shape_names).index("height")
    target = rng.uniform(1.50, 1.95, n)
    shape = scenes["shape"].clone()
    lo, hi = torch.zeros(n), torch.ones(n)
    for _ in range(30):
        shape[:, i] = 0.5 * (lo + hi)
        with torch.no_grad():
            short = stature(body, shape) < torch.as_tensor(target, dtype=torch.float32)
        lo, hi = torch.where(short, shape[:, i], lo), torch.where(short, hi, shape[:, i])
    scenes["shape"] = shape
    with torch.no_grad():
        h = stature(body, shape).numpy()
        from smplify.camera import project_points

        out = body(scenes["pose"], shape, scenes["global_orient"], scenes["transl"], layout="coco17_feet")
        K = torch.stack([c.K_tensor() for c in scenes["cams"]])
        scenes["xy"] = project_points(out.keypoints, K).numpy()
        scenes["xyz"] = out.keypoints.numpy()
    return h


def _cue(xyz: np.ndarray, rng, deg: float = 18.0):
    """A synthetic 3D cue of coco17_feet points ``xyz (K, 3)``: each bone of a tree over the
    points turned by ``deg`` about a random axis, rebuilt from the mid-hip outwards."""
    from smplify.keypoints import Keypoints3D

    parent = {5: 11, 6: 12, 7: 5, 8: 6, 9: 7, 10: 8, 13: 11, 14: 12, 15: 13, 16: 14, 0: 5, 1: 0, 2: 0, 3: 1, 4: 2,
              17: 15, 18: 15, 19: 15, 20: 16, 21: 16, 22: 16}
    out = xyz.copy()
    for j in sorted(parent, key=lambda j: _depth(j, parent)):
        p = parent[j]
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        a = math.radians(deg)
        v = xyz[j] - xyz[p]
        v = v * math.cos(a) + np.cross(axis, v) * math.sin(a) + axis * (axis @ v) * (1 - math.cos(a))
        out[j] = out[p] + v
    out -= 0.5 * (out[11] + out[12])
    return Keypoints3D("coco17_feet", out, np.ones(len(out)), frame="camera", source="synthetic")


def _depth(j, parent):
    return 0 if j not in parent else 1 + _depth(parent[j], parent)


def run(body, scenes, truth_h, setting: str, noise: float, cfg, seed: int) -> dict:
    from smplify.body.stature import stature
    from smplify.fitting.fitter import fit_people
    from smplify.keypoints import Keypoints2D

    rng = np.random.default_rng(seed + int(noise * 10))
    cue_rng = np.random.default_rng(seed + 777)
    eh, ed, pa, sd, secs = [], [], [], [], []
    for i, cam in enumerate(scenes["cams"]):
        xy = scenes["xy"][i] + rng.normal(0, noise, scenes["xy"][i].shape)
        conf = np.ones(len(xy), np.float32)
        conf[rng.uniform(size=len(xy)) < 0.10] = 0.0
        kp = Keypoints2D("coco17_feet", xy.astype(np.float32), conf)
        if setting == "height":
            kp = kp.with_height(float(truth_h[i]))
        if setting == "cue":
            kp = kp.with_points3d(_cue(scenes["xyz"][i], cue_rng))
        t0 = time.perf_counter()
        p = fit_people(body, [kp], cam, cfg).people[0]
        secs.append(time.perf_counter() - t0)
        if not p.ok:
            continue
        with torch.no_grad():
            h = float(stature(body, torch.as_tensor(p.shape)[None])[0])
        gt, fit = scenes["xyz"][i], p.keypoints3d
        zg, zf = 0.5 * (gt[11, 2] + gt[12, 2]), 0.5 * (fit[11, 2] + fit[12, 2])
        eh.append((h - truth_h[i]) / truth_h[i] * 100)
        ed.append((zf - zg) / zg * 100)
        pa.append(np.linalg.norm(procrustes(fit, gt) - gt, axis=-1).mean() * 1000)
        sd.append(getattr(p.quality, "depth_sd_m", float("nan")) / zf * 100)
    a_h, a_d = np.abs(eh), np.abs(ed)
    return {"n": len(eh), "h_med": np.median(a_h), "h_p90": np.percentile(a_h, 90), "h_bias": np.median(eh),
            "d_med": np.median(a_d), "d_p90": np.percentile(a_d, 90), "d_bias": np.median(ed),
            "pa": np.mean(pa), "sd": np.nanmedian(sd) if np.isfinite(sd).any() else float("nan"),
            "s": np.median(secs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--noise", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--settings", default="none,height,cue")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from smplify.body.registry import load_body_model
    from smplify.fitting.config import FitConfig, apply_overrides

    body = load_body_model("anny")
    scenes = make_scenes(body, args.n, args.seed)
    truth_h = _heights_shapes(body, scenes, np.random.default_rng(args.seed + 99))
    cfg = apply_overrides(FitConfig(), args.set)
    print(f"height benchmark ({time.strftime('%Y-%m-%d')}): {args.n} synthetic people, statures "
          f"{truth_h.min():.2f}-{truth_h.max():.2f} m, {args.noise:g} px noise; abs errors in % of the truth")
    print(f"{'setting':<10}{'n':>4}{'height med':>11}{'p90':>7}{'bias':>7}{'depth med':>11}{'p90':>7}{'bias':>7}"
          f"{'PA-MPJPE':>10}{'depth sd':>10}{'s/fit':>7}")
    for setting in args.settings.split(","):
        r = run(body, scenes, truth_h, setting, args.noise, cfg, args.seed)
        print(f"{setting:<10}{r['n']:>4}{r['h_med']:>10.1f}%{r['h_p90']:>6.1f}%{r['h_bias']:>+6.1f}%"
              f"{r['d_med']:>10.1f}%{r['d_p90']:>6.1f}%{r['d_bias']:>+6.1f}%{r['pa']:>10.1f}{r['sd']:>9.1f}%"
              f"{r['s']:>7.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
