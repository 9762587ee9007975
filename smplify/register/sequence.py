"""Sequences of scans (point-cloud or depth video, a folder of scans): one shape per sequence.

:func:`register_sequence`: the first frame is registered like a single scan (every start,
landmarks); each next frame starts from the previous frame's fit with the shape held (tracking);
then all frames are refined together as one problem, one shared shape, with a temporal
smoothness term (the joints' acceleration, :func:`acceleration_energy`). ``smooth=False`` gives
the frame-by-frame tracking alone (each frame its own shape, no temporal term), the baseline of
the benchmark.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from smplify.errors import InputFileError
from smplify.fitting.terms import build_priors
from smplify.register.config import RegisterConfig, ScanStage
from smplify.register.fit import fit_hypotheses
from smplify.register.inputs import MESH_SUFFIXES, TEXT_SUFFIXES, read_scan
from smplify.register.params import ScanParams
from smplify.register.pipeline import get_landmarks, register_loaded
from smplify.register.sampling import sample_scan
from smplify.register.scan import Scan
from smplify.register.scan_energy import ScanTarget
from smplify.register.search import model_subset

__all__ = ["acceleration_energy", "register_sequence", "list_sequence", "SequenceResult"]

_BODY = ("pose", "shape", "global_orient", "transl")


def acceleration_energy(joints: torch.Tensor, frames: int) -> torch.Tensor:
    """``(A * T,)`` per-body share of the units' ``sum_t mean_j |J_{t+1} - 2 J_t + J_{t-1}|^2`` (cm^2),
    ``joints`` ``(A * T, J, 3)`` unit-major."""
    J = joints.view(-1, frames, *joints.shape[1:]) * 100.0
    acc = J[:, 2:] - 2 * J[:, 1:-1] + J[:, :-2]
    e = (acc * acc).sum(-1).mean(-1).sum(-1)                       # (A,)
    return (e / frames).repeat_interleave(frames)


@dataclasses.dataclass
class SequenceResult:
    """Per-frame parameters ``pose (T, J-1, 3)``, ``global_orient``, ``transl`` ``(T, 3)``, one
    ``shape (S,)``, ``vertices (T, V, 3)`` (registration frame, metres), the first frame's
    :class:`~smplify.register.result.RegistrationResult`, and timings."""

    params: dict
    vertices: np.ndarray
    first: object
    timings: dict


def list_sequence(folder: str | os.PathLike) -> list[Path]:
    """The scan files of a folder, sorted by name."""
    p = Path(folder)
    files = sorted(f for f in p.iterdir() if f.suffix.lower() in MESH_SUFFIXES + TEXT_SUFFIXES + (".npy",))
    if not files:
        raise InputFileError(f"{p}: no scan files (PLY, OBJ, GLB, XYZ, PTS, NPY) in this folder")
    return files


def _track_stages(cfg: RegisterConfig) -> tuple[ScanStage, ...]:
    fine = cfg.stages[-1]
    return (ScanStage("track", _BODY, sigma_cm=3.0, rounds=1, iters=20, weights=dict(fine.weights)),
            dataclasses.replace(fine, iters=20))


def register_sequence(scans: Sequence, *, config: RegisterConfig | None = None, units: str | None = None,
                      up: str | None = None, smooth: bool = True, smoothness: float = 2.0) -> SequenceResult:
    """Register a sequence of scans (paths or :class:`Scan` s) with one shape (see the module doc).

    Args:
        smooth: refine all frames together with one shape and the smoothness term (else: the
            frame-by-frame tracking, each frame its own shape).
        smoothness: weight of :func:`acceleration_energy` in the refinement.
    """
    from smplify.body import load_body_model

    cfg = config or RegisterConfig()
    t0 = time.perf_counter()
    frames = [s if isinstance(s, Scan) else read_scan(s, units=units, up=up) for s in scans]
    if len(frames) < 2:
        raise InputFileError("a sequence needs at least two scans")
    body = load_body_model(cfg.body)
    old = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        warn: list = []
        lm = get_landmarks(frames[0], cfg.landmarks, warn)
        first = register_loaded(body, frames[0], dataclasses.replace(cfg, detail="off"), lm, {}, warn)
        priors = build_priors(body, cfg.priors)
        samples = [sample_scan(f, cfg.fit_points, cfg.dense_points, cfg.seed) for f in frames]
        midx = model_subset(body.num_vertices, cfg.model_points, cfg.seed)
        names = body.shape_names
        p = {k: torch.as_tensor(v)[None].float() for k, v in first.params.items()}
        track = [dict(p)]
        for t in range(1, len(frames)):
            tgt = ScanTarget.from_samples([samples[t]], [frames[t].viewpoint])
            P = ScanParams(body, track[-1], fixed_shape=names if smooth else ())
            P, _, _, _ = fit_hypotheses(body, P, tgt, _track_stages(cfg), priors, midx, candidates=cfg.candidates)
            track.append({k: v for k, v in P.current().items() if v is not None and k != "offsets"})
        t_track = time.perf_counter() - t0
        T = len(frames)
        init = {k: torch.cat([tr[k] for tr in track]) for k in ("pose", "global_orient", "transl")}
        init["shape"] = track[0]["shape"] if smooth else torch.cat([tr["shape"] for tr in track])
        if smooth:
            tgt = ScanTarget.from_samples(samples, [f.viewpoint for f in frames])
            P = ScanParams(body, init, frames=T)
            stage = dataclasses.replace(cfg.stages[-1], name="sequence", iters=30)

            def smooth_term(params, out, st, _T=T):
                return smoothness * acceleration_energy(out.joints, _T)

            P, _, _, _ = fit_hypotheses(body, P, tgt, (stage,), priors, midx, candidates=cfg.candidates,
                                        extra_terms=(smooth_term,))
            fin = P.current()
            fin["shape"] = fin["shape"][:1]
        else:
            fin = dict(init)
        with torch.no_grad():
            sh = fin["shape"] if fin["shape"].shape[0] == T else fin["shape"].expand(T, -1)
            verts = body(fin["pose"], sh, fin["global_orient"], fin["transl"], vertices=True).vertices.numpy()
    finally:
        torch.set_num_threads(old)
    return SequenceResult({k: v.numpy() for k, v in fin.items() if v is not None and k != "offsets"}, verts, first,
                          {"track": round(t_track, 2), "total": round(time.perf_counter() - t0, 2)})
