"""The floor step: synthetic images of several people on one floor, fitted with and without it.

    python tests/benchmarks/bench_floor.py [--images 8] [--people 3] [--lift 0.4] [--weights 0,1,4]

Each image: a camera 1.0-1.8 m above a floor, pitched 0-15 degrees down, 40-70 degrees FOV;
``--people`` bodies of held-out CMU poses (bench_fit_synthetic.py's scenes), statures 1.50-1.95 m
(bench_height.py's phenotypes), any yaw, 3-8 m away, each standing on the floor (its lowest
keypoint on it); with ``--lift`` the first person of every image is lifted that far off the floor
(a jump, or a person on a sofa). COCO-17+feet with 2 px noise and 10 % of the points dropped,
true focal; the people of an image fitted as one batch (``fit_images``). Prints per floor weight
(0 = the step off) the median absolute depth error (% of the truth) of the people on the floor,
of the lifted ones, the median error of the depth ratio between the people of an image (%), and
the PA-MPJPE (mm).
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
from bench_height import _heights_shapes  # noqa: E402


def make_images(body, n_img: int, n_people: int, lift: float, seed: int):
    """``n_img`` images of ``n_people`` each: cameras, people's truths and 2D."""
    import roma

    from smplify.camera import Camera, project_points
    from smplify.fitting.init import yaw_rotvec

    rng = np.random.default_rng(seed)
    sc = make_scenes(body, n_img * n_people, seed)
    _heights_shapes(body, sc, np.random.default_rng(seed + 99))
    images = []
    for m in range(n_img):
        W, H = 1280, 960
        cam = Camera.from_fov(W, H, float(rng.uniform(40, 70)))
        pitch = math.radians(rng.uniform(0, 15))
        Rp = roma.rotvec_to_rotmat(torch.tensor([-pitch, 0.0, 0.0]))   # camera looks down by `pitch`
        up = Rp @ torch.tensor([0.0, -1.0, 0.0])
        cam_h = float(rng.uniform(1.0, 1.8))
        people = []
        for k in range(n_people):
            i = m * n_people + k
            z = float(rng.uniform(3, 8))
            x = float(rng.uniform(-0.35, 0.35)) * z
            go = roma.rotmat_to_rotvec(Rp @ roma.rotvec_to_rotmat(yaw_rotvec(torch.tensor(rng.uniform(0, 2 * math.pi)))))
            with torch.no_grad():
                out = body(sc["pose"][i:i + 1], sc["shape"][i:i + 1], go[None].float(), torch.zeros(1, 3),
                           layout="coco17_feet")
            kp = out.keypoints[0]
            ground = Rp @ torch.tensor([x, 0.0, z])          # a point straight ahead, on the level
            # on the floor: its lowest keypoint at height -cam_h along up, above `ground`
            t = ground - up * float((ground @ up)) - kp.mean(0) + up * float((kp.mean(0) @ up))
            t = t + up * (-cam_h - float(((kp + t) @ up).min()) + (lift if k == 0 else 0.0))
            xyz = (kp + t).float()
            K = torch.as_tensor(cam.K(), dtype=torch.float32)
            xy = project_points(xyz[None], K)[0].numpy()
            people.append({"xyz": xyz.numpy(), "xy": xy, "lifted": lift > 0 and k == 0})
        images.append((cam, people))
    return images


def run(body, images, weight: float, seed: int) -> dict:
    from smplify.fitting.config import FitConfig
    from smplify.fitting.fitter import fit_images
    from smplify.fitting.floor import with_floor
    from smplify.keypoints import Keypoints2D

    cfg = with_floor(FitConfig(), weight) if weight > 0 else FitConfig()
    rng = np.random.default_rng(seed)
    items = []
    for cam, people in images:
        kps = []
        for p in people:
            xy = p["xy"] + rng.normal(0, 2.0, p["xy"].shape)
            conf = np.ones(len(xy), np.float32)
            conf[rng.uniform(size=len(xy)) < 0.10] = 0.0
            kps.append(Keypoints2D("coco17_feet", xy.astype(np.float32), conf))
        items.append((kps, cam, None))
    t0 = time.perf_counter()
    results = fit_images(body, items, cfg)
    secs = time.perf_counter() - t0
    on, off, ratio, pa = [], [], [], []
    for (cam, people), res in zip(images, results):
        zs = []
        for p, f in zip(people, res.people):
            zg = 0.5 * (p["xyz"][11, 2] + p["xyz"][12, 2])
            zf = 0.5 * (f.keypoints3d[11, 2] + f.keypoints3d[12, 2])
            (off if p["lifted"] else on).append(abs(zf - zg) / zg * 100)
            pa.append(np.linalg.norm(procrustes(f.keypoints3d, p["xyz"]) - p["xyz"], axis=-1).mean() * 1000)
            zs.append((zf, zg))
        for a in range(len(zs)):
            for b in range(a + 1, len(zs)):
                ratio.append(abs((zs[a][0] / zs[b][0]) / (zs[a][1] / zs[b][1]) - 1) * 100)
    return {"on": np.median(on), "on_p90": np.percentile(on, 90), "off": np.median(off) if off else float("nan"),
            "ratio": np.median(ratio) if ratio else float("nan"), "pa": np.mean(pa), "s": secs / len(images)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--images", type=int, default=8)
    ap.add_argument("--people", type=int, default=3)
    ap.add_argument("--lift", type=float, default=0.0, help="metres the first person of each image is lifted")
    ap.add_argument("--weights", default="0,1")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from smplify.body.registry import load_body_model

    body = load_body_model("anny")
    images = make_images(body, args.images, args.people, args.lift, args.seed)
    print(f"floor benchmark ({time.strftime('%Y-%m-%d')}): {args.images} images x {args.people} people, "
          f"first person lifted {args.lift:g} m; depth errors in % of the truth")
    print(f"{'weight':>7}{'on floor med':>14}{'p90':>7}{'lifted med':>12}{'ratio med':>11}{'PA-MPJPE':>10}{'s/image':>9}")
    for w in (float(x) for x in args.weights.split(",")):
        r = run(body, images, w, args.seed)
        print(f"{w:>7g}{r['on']:>13.1f}%{r['on_p90']:>6.1f}%{r['off']:>11.1f}%{r['ratio']:>10.1f}%{r['pa']:>10.1f}"
              f"{r['s']:>9.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
