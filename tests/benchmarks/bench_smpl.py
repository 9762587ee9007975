"""SMPL-family adapter timings on generated models of the official sizes (no real file needed).

Prints: load time of a .npz and of a chumpy-style .pkl, and forward+backward time of the
keypoints-only path (``layout=...``, ``vertices=False``) and of the full mesh, at batch 1 and 64,
for SMPL-sized (6,890 vertices, 24 joints) and SMPL-X-sized (10,475 vertices, 55 joints) models.
Run: ``python tests/benchmarks/bench_smpl.py [--threads N]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "body"))
from smpl_synth import make_model, write_npz, write_pkl  # noqa: E402

from smplify.body.smpl_model import load_smpl_family  # noqa: E402


def _time_step(model, batch: int, layout: str | None, vertices: bool, reps: int) -> float:
    params = {k: v.requires_grad_() for k, v in model.zero_params(batch).items()}
    with torch.no_grad():
        params["pose"].normal_(0, 0.3)

    def step():
        out = model(**params, layout=layout, vertices=vertices)
        loss = (out.vertices if vertices else out.keypoints).square().sum()
        loss.backward()

    for _ in range(3):
        step()
    t0 = time.perf_counter()
    for _ in range(reps):
        step()
    return (time.perf_counter() - t0) / reps * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} thread(s)")
    with tempfile.TemporaryDirectory() as tmp:
        for kind, nv, nb, layout in (("smpl", 6890, 10, "coco17_feet"), ("smplx", 10475, 400, "body25_hands")):
            arrays = make_model(kind, nv, num_betas=nb)
            npz, pkl = Path(tmp) / f"{kind}.npz", Path(tmp) / f"{kind}.pkl"
            write_npz(npz, arrays)
            write_pkl(pkl, arrays)
            for path in (npz, pkl):
                t0 = time.perf_counter()
                model = load_smpl_family(path, kind)
                print(f"{kind:6s} load {path.suffix}: {time.perf_counter() - t0:.2f} s "
                      f"({path.stat().st_size / 1e6:.0f} MB)")
            for batch in (1, 64):
                kp = _time_step(model, batch, layout, False, 50 if batch == 1 else 10)
                full = _time_step(model, batch, None, True, 20 if batch == 1 else 3)
                print(f"{kind:6s} B={batch:<3d} fwd+bwd keypoints ({layout}) {kp:7.2f} ms | "
                      f"full mesh {full:7.2f} ms | x{full / kp:.1f}")


if __name__ == "__main__":
    main()
