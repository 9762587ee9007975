"""Reproduce every weight file in ``priors/data`` from the shared CMU mocap: ``train`` steps.

``python -m smplify.priors train [STEP ...] [--mocap-dir DIR] [--out-dir DIR]`` runs the steps in
:data:`STEPS` order (all when none is named) and prints their figures. Steps:

- ``corpus``: read, resample, de-duplicate, split -> ``corpus_cmu_v1.npz`` (skeleton-agnostic)
  and ``corpus_anny_v1.npz`` (retargeted to anny cmu_mb), float16;
- ``gmm``: EM fit of the 16-component GMM -> ``gmm_cmu_mb_v1.npz``, with held-out figures
  (``--seed N`` starts its EM elsewhere, ``--gmm-components K`` changes its size,
  ``--gmm-untwisted LeftArm,RightArm [--gmm-twist-sd-scale S]`` models those joints' swing and
  gives their twist about the bone a Gaussian of its own; the shipped file is seed 0, 16
  components, nothing untwisted: see ``tests/benchmarks/bench_prior_seeds.py``);
- ``vae``: VAE training on the CPU -> ``vae_cmu_mb_v1.pt``, with held-out figures.

Other modules add steps without editing this file: a module of :data:`PLUGIN_MODULES` that
defines ``TRAIN_STEPS = {"name": fn}`` (``fn(ctx: TrainContext) -> dict`` of figures) gets them
run after ours; or call :func:`register_step`.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["TrainContext", "STEPS", "PLUGIN_MODULES", "register_step", "all_steps", "run_steps",
           "step_corpus", "step_gmm", "step_vae", "main"]


@dataclasses.dataclass
class TrainContext:
    """What every step gets: ``mocap_dir`` (the CMU folder), ``out_dir`` (where weight files go,
    default ``priors/data``), ``seed``, ``verbose``, ``threads`` (torch CPU threads),
    ``gmm_components`` (the GMM step's mixture size; 16 ships), ``gmm_untwisted`` and
    ``gmm_twist_sd_scale`` (joints whose twist the GMM leaves to a Gaussian of its own, and that
    Gaussian's sd over the data's: :func:`smplify.priors.gmm.train_gmm`; none ship)."""

    mocap_dir: Path
    out_dir: Path
    seed: int = 0
    verbose: bool = True
    threads: int = 2
    gmm_components: int = 16
    gmm_untwisted: tuple[str, ...] = ()
    gmm_twist_sd_scale: float = 1.0

    def data_file(self, name: str) -> Path:
        """``out_dir / name`` if a step wrote it, else the shipped ``priors/data/name``."""
        from smplify.priors.corpus import DATA_DIR

        p = self.out_dir / name
        return p if p.exists() else DATA_DIR / name


def step_corpus(ctx: TrainContext) -> dict:
    """Build ``corpus_cmu_v1.npz`` and ``corpus_anny_v1.npz`` in ``ctx.out_dir``."""
    from smplify.body.registry import load_body_model
    from smplify.priors.corpus import build_corpus, save_npz
    from smplify.priors.retarget import rest_directions, rest_skeleton_of, retarget

    raw = build_corpus(ctx.mocap_dir, verbose=ctx.verbose)
    save_npz(ctx.out_dir / "corpus_cmu_v1.npz", raw)
    body = load_body_model("anny")
    names, parents, heads, tails = rest_skeleton_of(body)
    dirs = rest_directions(names, parents, heads, tails)
    # retarget from the float16-rounded rows, exactly what load_raw_corpus gives back
    pose, glob = retarget(raw["rot"].astype(np.float16).astype(np.float64), names, parents, dirs)
    keys = ("clip", "frame", "clip_names", "clip_split", "fps")
    save_npz(ctx.out_dir / "corpus_anny_v1.npz", {
        "pose": pose, "global_orient": glob, "joint_names": np.asarray(names[1:]),
        **{k: raw[k] for k in keys}})
    sizes = {p: (ctx.out_dir / p).stat().st_size / 1e6
             for p in ("corpus_cmu_v1.npz", "corpus_anny_v1.npz")}
    return {"frames": int(len(pose)), **{f"{k} MB": round(v, 2) for k, v in sizes.items()}}


def step_gmm(ctx: TrainContext) -> dict:
    """Fit the GMM on the train split; write ``gmm_cmu_mb_v1.npz``; held-out figures."""
    from smplify.priors.gmm import train_gmm

    return train_gmm(ctx, k=ctx.gmm_components, untwisted=ctx.gmm_untwisted,
                     twist_sd_scale=ctx.gmm_twist_sd_scale)


def step_vae(ctx: TrainContext) -> dict:
    """Train the VAE on the train split; write ``vae_cmu_mb_v1.pt``; held-out figures."""
    from smplify.priors.vae import train_vae

    return train_vae(ctx)


#: our steps, in run order
STEPS: dict[str, Callable[[TrainContext], dict]] = {
    "corpus": step_corpus, "gmm": step_gmm, "vae": step_vae,
}
#: modules whose ``TRAIN_STEPS`` dict is appended (missing modules are skipped)
PLUGIN_MODULES = ("smplify.priors.capsules", "smplify.priors.bending", "smplify.priors.shape_prior",
                  "smplify.priors.gravity")
_EXTRA: dict[str, Callable[[TrainContext], dict]] = {}


def register_step(name: str, fn: Callable[[TrainContext], dict]) -> None:
    """Add a step run after the built-in ones (``fn(ctx) -> dict`` of figures to print)."""
    _EXTRA[name] = fn


def all_steps() -> dict[str, Callable[[TrainContext], dict]]:
    """Built-in steps, then the plugin modules' ``TRAIN_STEPS``, then registered ones."""
    steps = dict(STEPS)
    for mod in PLUGIN_MODULES:
        try:
            m = importlib.import_module(mod)
        except ImportError:
            continue
        steps.update(getattr(m, "TRAIN_STEPS", {}) or {})
    steps.update(_EXTRA)
    return steps


def run_steps(names: list[str] | None, ctx: TrainContext) -> dict[str, dict]:
    """Run the named steps (all when ``None``/empty) in order; returns ``{step: figures}``."""
    import torch

    from smplify.errors import ConfigError

    torch.set_num_threads(ctx.threads)
    steps = all_steps()
    unknown = [n for n in names or [] if n not in steps]
    if unknown:
        raise ConfigError(f"unknown training step(s) {unknown}; available: {list(steps)}")
    todo = [n for n in steps if not names or n in names]
    ctx.out_dir.mkdir(parents=True, exist_ok=True)
    results, t_all = {}, time.perf_counter()
    for name in todo:
        t0 = time.perf_counter()
        print(f"== {name}", flush=True)
        figs = steps[name](ctx) or {}
        figs["seconds"] = round(time.perf_counter() - t0, 1)
        results[name] = figs
        for k, v in figs.items():
            print(f"   {name}.{k}: {v}", flush=True)
    print(f"== done in {time.perf_counter() - t_all:.0f} s: {', '.join(todo)}")
    return results


def add_arguments(ap: argparse.ArgumentParser) -> None:
    from smplify.priors.corpus import DATA_DIR, default_mocap_dir

    ap.add_argument("steps", nargs="*", help="steps to run (default: all, in order)")
    ap.add_argument("--mocap-dir", type=Path, default=default_mocap_dir(),
                    help="CMU mocap folder with asfamc/ and bvh/ (default ../shared/data/mocap/cmu)")
    ap.add_argument("--out-dir", type=Path, default=DATA_DIR, help="where weight files go")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--gmm-components", type=int, default=16, metavar="K",
                    help="the gmm step's number of components (16 ships)")
    ap.add_argument("--gmm-untwisted", default="", metavar="JOINTS",
                    help="comma-separated joints whose twist the GMM leaves out (its own Gaussian)")
    ap.add_argument("--gmm-twist-sd-scale", type=float, default=1.0, metavar="S",
                    help="the twist Gaussian's sd, times the data's (0: no twist term)")
    ap.add_argument("--list", action="store_true", help="list the steps and exit")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m smplify.priors train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(ap)
    args = ap.parse_args(argv)
    if args.list:
        for name, fn in all_steps().items():
            print(f"{name}: {(fn.__doc__ or '').strip().splitlines()[0] if fn.__doc__ else ''}")
        return 0
    if args.gmm_components < 1:
        ap.error(f"--gmm-components {args.gmm_components}: need at least 1")
    from smplify.priors.pose_prior import PRIOR_JOINTS_CMU_MB

    untwisted = tuple(j for j in args.gmm_untwisted.split(",") if j)
    unknown = [j for j in untwisted if j not in PRIOR_JOINTS_CMU_MB]
    if unknown:
        ap.error(f"--gmm-untwisted: {unknown} are not the GMM's joints; use some of "
                 f"{', '.join(PRIOR_JOINTS_CMU_MB)}")
    if args.gmm_twist_sd_scale < 0:
        ap.error(f"--gmm-twist-sd-scale {args.gmm_twist_sd_scale}: must be >= 0")
    ctx = TrainContext(mocap_dir=args.mocap_dir, out_dir=args.out_dir, seed=args.seed,
                       threads=args.threads, gmm_components=args.gmm_components,
                       gmm_untwisted=untwisted,
                       gmm_twist_sd_scale=args.gmm_twist_sd_scale)
    run_steps(args.steps, ctx)
    return 0
