"""Benchmark the anny body model: forward+backward of the keypoints-only path vs the full mesh,
at batch 1 and 64, and the first (cold) vs warm model load.

    python tests/benchmarks/bench_body.py [--threads N] [--reps R] [--cold-anny]

Default: 1 torch thread (stable figures on a shared machine); ``--threads 0`` keeps torch's default.
Figures are medians over ``--reps`` steps.

Timed:
- ``keypoints``: ``forward(layout="coco17_feet")`` + backward of a loss on the 23 keypoints;
- ``full mesh``: ``forward(vertices=True)`` + regression of the same 23 keypoints from the mesh
  (what a model without the fast path does) + backward;
- ``warm load``: a fresh process importing smplify.body and building ``AnnyBody`` from our cache
  (torch import time reported separately);
- ``cold load``: building our compact cache from anny's already-built data into a temp folder;
  with ``--cold-anny`` also anny's own first build (~1 minute, ~800 MB in a temp folder).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import torch


def _time(fn, reps: int) -> float:
    for _ in range(3):
        fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    ts.sort()
    return 1000 * ts[len(ts) // 2]


def bench_forward(model, batch: int, reps: int) -> tuple[float, float]:
    g = torch.Generator().manual_seed(0)
    pose = (0.3 * torch.randn(batch, 30, 3, generator=g)).requires_grad_(True)
    shape = torch.full((batch, 6), 0.5).requires_grad_(True)
    go = torch.zeros(batch, 3).requires_grad_(True)
    tr = torch.zeros(batch, 3).requires_grad_(True)
    target = torch.randn(batch, 23, 3, generator=g)

    def kp_only():
        out = model(pose, shape, go, tr, layout="coco17_feet")
        ((out.keypoints - target) ** 2).sum().backward()

    def full():
        out = model(pose, shape, go, tr, vertices=True)
        kp = model.regress_from_mesh(out.vertices, out.joints, "coco17_feet")
        ((kp - target) ** 2).sum().backward()

    return _time(kp_only, reps), _time(full, max(5, reps // 4) if batch > 1 else reps)


def warm_load() -> tuple[float, float]:
    code = ("import time; t0 = time.perf_counter(); import torch; t1 = time.perf_counter();"
            "from smplify.body.anny_model import AnnyBody; m = AnnyBody();"
            "print(t1 - t0, time.perf_counter() - t1)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    torch_s, load_s = map(float, out.stdout.split())
    return torch_s, load_s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1; 0: torch's default)")
    ap.add_argument("--reps", type=int, default=40)
    ap.add_argument("--cold-anny", action="store_true", help="also time anny's own first build")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    from smplify.body import anny_cache as ac
    from smplify.body.registry import load_body_model

    model = load_body_model("anny")
    print(f"anny body model, {torch.get_num_threads()} torch thread(s), float32, CPU")
    for batch in (1, 64):
        kp, full = bench_forward(model, batch, args.reps)
        print(f"batch {batch:>2}: keypoints-only fwd+bwd {kp:7.2f} ms | full mesh fwd+bwd {full:7.2f} ms"
              f" | ratio {full / kp:5.1f}x")
    torch_s, load_s = warm_load()
    print(f"warm load (fresh process, our cache -> AnnyBody): {load_s:.2f} s (+ import torch {torch_s:.2f} s)")
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        ac.build_cache(os.path.join(tmp, "anny.pt"), verbose=False)
        print(f"cold load, our cache built from anny's already-built data: {time.perf_counter() - t:.1f} s")
        if args.cold_anny:
            env = dict(os.environ, ANNY_CACHE_DIR=os.path.join(tmp, "anny"),
                       SMPLIFY_CACHE_DIR=os.path.join(tmp, "ours"))
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", "from smplify.body.anny_cache import build_cache; build_cache()"],
                           env=env, check=True)
            print(f"cold load from nothing (anny's own build + ours): {time.perf_counter() - t:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
