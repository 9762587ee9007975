"""Seated people: synthetic chair and floor sitters (held-out upper bodies on seated legs).

    python tests/benchmarks/bench_seated.py [--n 12] [--kinds chair,floor] [--priors-dir DIR] [--views DIR]

Poses: :func:`smplify.priors.seated.seated_variants` of the corpus' *test* split (upper bodies
the priors never saw), cameras and shapes as ``bench_fit_synthetic.py`` draws them, COCO-17+feet
with 2 px noise and 10 % of the points dropped, true focal. Prints per kind the PA-MPJPE (mm), the
mean angle (degrees) between the fitted and the true thighs and shins after the similarity
alignment, and how many fits have a hip flexed by less than 45 degrees (a sitter fitted
standing). ``--views DIR`` writes the report pictures (overlay and side view) of the first fits;
``--priors-dir`` fits with other prior files (as ``bench_fit_h36m.py --priors-dir``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fit_synthetic import make_scenes, procrustes  # noqa: E402

# coco17_feet: hips 11/12, knees 13/14, ankles 15/16, shoulders 5/6
LEGS = [(11, 13), (13, 15), (12, 14), (14, 16)]


def _hip_flexion(k: np.ndarray) -> list[float]:
    """Degrees between each thigh and the torso's downward direction (0 standing, 90 seated)."""
    down = 0.5 * (k[11] + k[12]) - 0.5 * (k[5] + k[6])
    down /= np.linalg.norm(down)
    out = []
    for a, b in ((11, 13), (12, 14)):
        t = (k[b] - k[a]) / np.linalg.norm(k[b] - k[a])
        out.append(float(np.degrees(np.arccos(np.clip(t @ down, -1, 1)))))
    return out


def seated_scenes(body, n: int, kind: str, seed: int):
    from smplify.camera import project_points
    from smplify.priors.corpus import load_corpus
    from smplify.priors.seated import seated_variants

    sc = make_scenes(body, n, seed)
    pose = seated_variants(load_corpus("test"), body.joint_names[1:], kind, np.random.default_rng(seed + 5), n)
    sc["pose"] = torch.as_tensor(pose)
    with torch.no_grad():
        out = body(sc["pose"], sc["shape"], sc["global_orient"], sc["transl"], layout="coco17_feet")
    K = torch.stack([c.K_tensor() for c in sc["cams"]])
    sc["xy"], sc["xyz"] = project_points(out.keypoints, K).numpy(), out.keypoints.numpy()
    return sc


def run(body, sc, views: Path | None, tag: str, seed: int) -> dict:
    from smplify.fitting.fitter import fit_people
    from smplify.keypoints import Keypoints2D

    rng = np.random.default_rng(seed)
    pa, leg, standing = [], [], 0
    for i, cam in enumerate(sc["cams"]):
        xy = sc["xy"][i] + rng.normal(0, 2.0, sc["xy"][i].shape)
        conf = np.ones(len(xy), np.float32)
        conf[rng.uniform(size=len(xy)) < 0.10] = 0.0
        res = fit_people(body, [Keypoints2D("coco17_feet", xy.astype(np.float32), conf)], cam)
        p = res.people[0]
        if not p.ok:
            continue
        gt, fit = sc["xyz"][i], p.keypoints3d
        al = procrustes(fit, gt)
        pa.append(np.linalg.norm(al - gt, axis=-1).mean() * 1000)
        for a, b in LEGS:
            u, v = al[b] - al[a], gt[b] - gt[a]
            leg.append(np.degrees(np.arccos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1, 1))))
        standing += int(min(_hip_flexion(fit)) < 45)
        if views is not None and i < 3:
            from smplify.io.options import OutputOptions
            from smplify.io.outputs import write_fit_outputs

            img = np.full((cam.height, cam.width, 3), 255, np.uint8)
            write_fit_outputs(res, img, views / f"{tag}_{i}", body=body,
                              options=OutputOptions(views=("report",), mesh_formats=(), write_npz=False))
    return {"n": len(pa), "pa": np.mean(pa), "leg": np.mean(leg), "standing": standing}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--kinds", default="chair,floor")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--views", type=Path, default=None)
    ap.add_argument("--priors-dir", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.priors_dir is not None:
        from bench_fit_h36m import use_priors_dir

        use_priors_dir(args.priors_dir)
    torch.set_num_threads(1)
    from smplify.body.registry import load_body_model

    body = load_body_model("anny")
    print(f"seated benchmark ({time.strftime('%Y-%m-%d')}): {args.n} fits per kind, held-out upper bodies"
          + (f", priors {args.priors_dir}" if args.priors_dir else ""))
    for kind in args.kinds.split(","):
        r = run(body, seated_scenes(body, args.n, kind, args.seed), args.views, kind, args.seed)
        print(f"{kind:<6} n {r['n']:>3}  PA-MPJPE {r['pa']:6.1f} mm  thigh/shin angle {r['leg']:5.1f} deg  "
              f"fitted standing {r['standing']}/{r['n']}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
