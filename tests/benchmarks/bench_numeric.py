"""Numeric robustness at scale: many fits of random and degenerate 2D keypoints, 0 non-finite values.

Each fit is one person of one image, fitted through :func:`smplify.fitting.fitter.fit_images` in
batches, with the CLI's quick settings (``--hypotheses 1 --retrieved 0 --max-iters 3
--pose-prior l2``) so 1,000 fits take minutes on a laptop. Inputs, cycling through these kinds:

- ``plausible``: a standing COCO-17 person, scaled, moved and jittered, random confidences;
- ``identical``: every point at one pixel (not fitted: ``ok`` false); ``collinear``: points on one line;
- ``huge``: coordinates of 1e7 px; ``tiny_image``: a 1x1 image, points inside it (both ``ok`` false);
- ``few``: two or three usable points (too few to fit: ``ok`` false);
- ``outside``: points far outside the image, negative included (``ok`` false); ``nan_mix``: half NaN/inf;
- ``low_conf``: confidences of 1e-6; ``random``: uniform noise over the image.

Every number of every ``result.json`` document (quality fields included) and every array of the
fit must be finite. Then the first ``--repeat`` images (whole batches) are fitted again in the
same batches: the documents, timings aside, must be the same bytes.

    python tests/benchmarks/bench_numeric.py              # 1,000 fits
    python tests/benchmarks/bench_numeric.py --n 100 --repeat 20
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

KINDS = ("plausible", "identical", "collinear", "huge", "tiny_image", "few", "outside", "nan_mix",
         "low_conf", "random")
COCO17 = np.array([[320, 80], [330, 70], [310, 70], [340, 75], [300, 75], [360, 120], [280, 120], [380, 180],
                   [260, 180], [390, 240], [250, 240], [345, 250], [295, 250], [350, 330], [290, 330],
                   [355, 410], [285, 410]], float)


def make_case(kind: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(xy (17, 2) px, conf (17,), image width, height) of one input of ``kind``."""
    W, H = 640, 480
    conf = rng.uniform(0.3, 1.0, 17)
    base = (COCO17 - [320, 240]) * rng.uniform(0.2, 1.5) + [320, 240] + rng.uniform(-100, 100, 2)
    xy = base + rng.normal(0, 5, (17, 2))
    if kind == "identical":
        xy = np.tile(rng.uniform(0, 640, 2), (17, 1))
    elif kind == "collinear":
        t = np.linspace(0, 1, 17)[:, None]
        xy = rng.uniform(0, 640, 2) + t * rng.uniform(-400, 400, 2)
    elif kind == "huge":
        xy = base * 1e7 / 640
    elif kind == "tiny_image":
        W = H = 1
        xy = rng.uniform(0, 1, (17, 2))
    elif kind == "few":
        conf[rng.permutation(17)[: 17 - rng.integers(2, 4)]] = 0.0
    elif kind == "outside":
        xy = base + rng.choice([-1, 1], 2) * rng.uniform(2e3, 5e4)
    elif kind == "nan_mix":
        bad = rng.permutation(17)[:8]
        xy[bad[:4]] = np.nan
        xy[bad[4:]] = np.inf
    elif kind == "low_conf":
        conf[:] = 1e-6
    elif kind == "random":
        xy = rng.uniform([0, 0], [W, H], (17, 2))
    return xy.astype(np.float32), conf.astype(np.float32), W, H


def _nonfinite(x, where: str = ""):
    if isinstance(x, dict):
        for k, v in x.items():
            if k != "timings":
                yield from _nonfinite(v, f"{where}.{k}")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            yield from _nonfinite(v, f"{where}[{i}]")
    elif isinstance(x, float) and not math.isfinite(x):
        yield where


def _doc(res) -> bytes:
    d = res.to_dict()
    d.pop("timings", None)
    return json.dumps(d, sort_keys=True).encode()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=25, help="images per fit_images call")
    ap.add_argument("--repeat", type=int, default=50, help="images fitted twice for the determinism check")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    import torch

    from smplify.body.registry import load_body_model
    from smplify.camera import Camera
    from smplify.cli.fit_flags import config_from_args
    from smplify.cli.main import parse
    from smplify.fitting.fitter import fit_images
    from smplify.keypoints import Keypoints2D

    torch.manual_seed(0)
    cfg = config_from_args(parse(["x.jpg", "--hypotheses", "1", "--retrieved", "0", "--max-iters", "3",
                                  "--pose-prior", "l2"]))
    body = load_body_model("anny")
    rng = np.random.default_rng(a.seed)
    items, kinds = [], []
    for i in range(a.n):
        kind = KINDS[i % len(KINDS)]
        xy, conf, W, H = make_case(kind, rng)
        items.append(([Keypoints2D("coco17", xy, conf)], Camera.from_fov(W, H), f"{kind}_{i}.jpg"))
        kinds.append(kind)
    t0 = time.perf_counter()
    results = []
    for s in range(0, a.n, a.batch):
        results += fit_images(body, items[s:s + a.batch], cfg, model_spec="anny")
    dt = time.perf_counter() - t0
    bad: dict[str, int] = {k: 0 for k in KINDS}
    ok: dict[str, int] = {k: 0 for k in KINDS}
    examples = []
    for kind, res in zip(kinds, results):
        where = list(_nonfinite(res.to_dict()))
        for p in res.people:
            ok[kind] += int(p.ok)
            for name in ("pose", "shape", "transl", "global_orient", "joints3d", "vertices"):
                v = getattr(p, name, None)
                if v is not None and not np.isfinite(np.asarray(v, float)).all():
                    where.append(f"people.{name}")
        bad[kind] += int(bool(where))
        if where and len(examples) < 5:
            examples.append((res.image_path, where[:3]))
    m = min(-(-a.repeat // a.batch) * a.batch, a.n)  # whole batches: the same inputs in the same batches
    again = []
    for s in range(0, m, a.batch):
        again += fit_images(body, items[s:s + a.batch], cfg, model_spec="anny")
    same = sum(_doc(x) == _doc(y) for x, y in zip(results[:m], again))
    print(f"bench_numeric: {a.n} fits in {dt:.1f} s ({dt / a.n * 1000:.0f} ms per fit, batches of {a.batch})")
    print(f"{'kind':<12} {'fits':>5} {'ok':>5} {'non-finite':>10}")
    for k in KINDS:
        print(f"{k:<12} {kinds.count(k):>5} {ok[k]:>5} {bad[k]:>10}")
    print(f"non-finite results: {sum(bad.values())} of {a.n}" + (f"; e.g. {examples}" if examples else ""))
    print(f"determinism: {same} of {m} result documents byte-identical on a second fit")


if __name__ == "__main__":
    main()
