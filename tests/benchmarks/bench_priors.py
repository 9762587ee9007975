"""Pose-prior figures on the held-out (test split) CMU frames, and energy timings.

    python tests/benchmarks/bench_priors.py [--noise-deg 30] [--batch 64]

Prints, for the shipped GMM and VAE (anny cmu_mb): mean energy on test frames vs the same frames
with a random rotation of ``--noise-deg`` degrees per prior joint, the fraction of noisy frames
scoring above the 95th percentile of clean ones, the VAE's reconstruction error (degrees per
joint), and the time of ``energy`` (+ backward) for a batch on this CPU.
"""

from __future__ import annotations

import argparse
import time

import torch


def _time(fn, reps: int = 20) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--noise-deg", type=float, default=30.0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from smplify.priors import load_corpus, load_pose_prior
    from smplify.priors.gmm import gmm_figures
    from smplify.priors.vae import vae_figures

    test = load_corpus("test")
    print(f"test split: {len(test)} frames (CMU, by motion file; see priors/data/CREDITS.md)")
    for kind, figures in (("gmm", gmm_figures), ("vae", vae_figures)):
        prior = load_pose_prior(kind, "anny")
        figs = figures(prior, test, deg=args.noise_deg)
        print(f"[{kind}] " + ", ".join(f"{k}={v}" for k, v in figs.items()))
        x = torch.as_tensor(test[: args.batch]).clone().requires_grad_()

        def step():
            e = prior.energy(x).sum()
            e.backward()

        with torch.no_grad():
            fwd = _time(lambda: prior.energy(x))
        print(f"[{kind}] energy on batch {args.batch}: {fwd:.2f} ms forward, "
              f"{_time(step):.2f} ms forward+backward")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
