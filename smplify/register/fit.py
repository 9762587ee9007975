"""Optimise a batch of registration hypotheses through the stages of a
:class:`~smplify.register.config.RegisterConfig`.

Each stage runs ``rounds`` rounds; a round fixes each hypothesis's visible model points
(:func:`~smplify.register.scan_energy.make_round`; closest points are found at every
evaluation) and runs the batched L-BFGS (:func:`smplify.fitting.optimizer.lbfgs_batched`) for
``iters`` iterations on the stage's energy. After a stage, the ``keep`` lowest-energy hypotheses go on. The same runner
fits sequences: a unit is then ``T`` frames sharing one shape.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import torch

from smplify.fitting.optimizer import energy_and_grad, lbfgs_batched
from smplify.register.params import BLOCKS, ScanParams
from smplify.register.scan_energy import ScanTarget, make_round, stage_energy

__all__ = ["StageLog", "fit_hypotheses", "posed_vertices"]


@dataclasses.dataclass
class StageLog:
    """What a stage did: ``seconds``, ``evaluations``, ``energy`` per unit at its end, ``kept``."""

    name: str
    seconds: float
    evaluations: int
    energy: list
    kept: list


def posed_vertices(body, p: dict) -> torch.Tensor:
    """``(B, V, 3)`` the meshes of parameters ``p`` (no gradient)."""
    with torch.no_grad():
        return body(p["pose"], p["shape"], p["global_orient"], p["transl"], vertices=True,
                    rest_offsets=p.get("offsets")).vertices


def fit_hypotheses(body, params: ScanParams, target: ScanTarget, stages: Sequence, priors, model_idx: torch.Tensor,
                   *, candidates: int = 2, extra_terms: Sequence[Callable] = (),
                   names: list[str] | None = None) -> tuple[ScanParams, torch.Tensor, list[StageLog], list[str]]:
    """Run ``stages`` on ``params`` (pruned in place).

    Returns:
        ``(params, energy (U,), logs, names)`` with the surviving units, best first.
    """
    faces_np = body.faces.numpy()
    faces_t = body.faces
    names = list(names or [f"h{u}" for u in range(params.U)])
    logs: list[StageLog] = []
    f = torch.zeros(params.U)
    for stage in stages:
        t0 = time.perf_counter()
        free = tuple(b for b in BLOCKS if b in stage.optimize)
        evals = 0
        for _ in range(stage.rounds):
            rnd = make_round(posed_vertices(body, params.current()), faces_np, target, model_idx)
            fn = energy_and_grad(stage_energy(body, params, free, stage, target, rnd, priors, faces_t,
                                              model_idx, extra_terms, candidates))
            x, f, st = lbfgs_batched(fn, params.pack(free), max_iters=stage.iters, max_step=0.05)
            params.unpack(x, free)
            evals += st.evaluations
        order = torch.argsort(f)
        if stage.keep and stage.keep < params.U:
            order = order[:stage.keep]
        kept = [names[i] for i in order.tolist()]
        logs.append(StageLog(stage.name, time.perf_counter() - t0, evals, [float(v) for v in f], kept))
        params.select(order)
        f = f[order]
        names = kept
    return params, f, logs, names
