"""Optimise a batch of registration hypotheses through the stages of a
:class:`~smplify.register.config.RegisterConfig`, with the image fitter's machinery.

Every round of a stage is one :func:`smplify.fitting.search.fit_stages` step on the
hypotheses (batched L-BFGS over the registered terms the stage weights,
:mod:`smplify.fitting.terms`): the scan terms find their correspondences from the bodies the
round starts from (:mod:`smplify.fitting.scan_data`), so each round refreshes them. After a
stage the ``keep`` lowest-energy units go on. The same runner fits sequences: a unit is then
``T`` frames sharing one shape.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import torch

from smplify.fitting.config import CameraStageConfig, FitConfig, StageConfig
from smplify.fitting.objective import PriorSet
from smplify.fitting.problem import FitProblem
from smplify.fitting.search import Hypotheses, Search, fit_stages, ranked
from smplify.register.scan_problem import with_round

__all__ = ["StageLog", "fit_config", "stage_config", "fit_hypotheses", "posed_vertices"]


@dataclasses.dataclass
class StageLog:
    """What a stage did: ``seconds``, ``iterations`` (the most any unit made, summed over the
    rounds), ``energy`` per unit at its end, ``kept``."""

    name: str
    seconds: float
    iterations: int
    energy: list
    kept: list


def posed_vertices(body, p: dict) -> torch.Tensor:
    """``(B, V, 3)`` the meshes of parameters ``p`` (no gradient)."""
    with torch.no_grad():
        return body(p["pose"], p["shape"], p["global_orient"], p["transl"], vertices=True,
                    rest_offsets=p.get("offsets")).vertices


def fit_config(cfg, fixed_shape: tuple[str, ...] = ()) -> FitConfig:
    """The fitter settings of a registration ``cfg`` (no camera; its priors and optimiser)."""
    return FitConfig(camera=CameraStageConfig(enabled=False), priors=cfg.priors, optimizer=cfg.optimizer,
                     fixed_shape=tuple(fixed_shape), threads=0)


def stage_config(stage, landmarks: bool, bones: bool = False) -> StageConfig:
    """The :class:`~smplify.fitting.config.StageConfig` of a scan stage's round (every weight
    it does not name off; the landmark term off without landmarks, the bone-direction term
    without a bone cue)."""
    w = {"reprojection": 0.0, "pose_prior": 0.0, "shape_prior": 0.0, "bending": 0.0}
    w |= {k: v for k, v in stage.weights if k not in ("coupling", "laplacian")}
    if not landmarks:
        w["scan_landmarks"] = 0.0
    if not bones:
        w["scan_bone_directions"] = 0.0
    return StageConfig(stage.name, weights=w, optimize=tuple(stage.optimize), max_iters=stage.iters)


def fit_hypotheses(body, prob: FitProblem, stages: Sequence, cfg: FitConfig, priors: PriorSet,
                   names: list[str] | None = None) -> tuple[FitProblem, torch.Tensor, list[StageLog], list[str]]:
    """Run the scan ``stages`` on the units of ``prob`` (from ``prob.init``).

    Returns:
        ``(problem (its init: the fitted parameters), energy (U,), logs, names)`` with the
        surviving units, best first.
    """
    search = Search(body, cfg, priors)
    T = prob.group_size
    U = prob.batch // T
    names = list(names or [f"h{u}" for u in range(U)])
    lm = "scan_landmarks" in prob.data
    h = Hypotheses(prob, people=1)
    logs: list[StageLog] = []
    energy = torch.zeros(U)
    for stage in stages:
        t0 = time.perf_counter()
        sc = stage_config(stage, lm, "scan_bone_dir" in prob.data)
        iters = 0
        for _ in range(stage.rounds):
            h = fit_stages(search, Hypotheses(with_round(h.problem, stage), people=1), (sc,))
            iters += int(h.iterations.max()) if h.iterations is not None else 0
        energy = ranked(h.energy.reshape(-1))
        order = torch.argsort(energy)
        if stage.keep and stage.keep < len(order):
            order = order[:stage.keep]
        kept = [names[i] for i in order.tolist()]
        logs.append(StageLog(stage.name, time.perf_counter() - t0, iters, [float(v) for v in energy], kept))
        rows = (order[:, None] * T + torch.arange(T)).reshape(-1)
        h = h.take(rows, {k: v[rows] for k, v in h.params.items()})
        h = dataclasses.replace(h, energy=energy[order][None])
        energy, names = energy[order], kept
    return h.problem, energy, logs, names
