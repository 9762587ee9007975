"""Sequences of scans (point-cloud or depth video, a folder of scans): one shape per sequence.

:func:`register_sequence`: the first frame is registered like a single scan (every start,
landmarks); each next frame starts from the previous frame's fit, with its own landmarks
(tracking; the shape held when the sequence shares one);
then all frames are refined together as one problem, one shared shape, with the registered
``smoothness`` term (:mod:`smplify.fitting.terms.smoothness`: the keypoints' accelerations).
``smooth=False`` gives the frame-by-frame tracking alone (each frame its own shape, no temporal
term), the baseline of the benchmark.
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
from smplify.fitting.terms.smoothness import smoothness_data
from smplify.register.config import RegisterConfig, ScanStage
from smplify.register.fit import fit_config, fit_hypotheses
from smplify.register.inputs import MESH_SUFFIXES, TEXT_SUFFIXES, read_scan
from smplify.register.pipeline import get_landmarks, register_loaded
from smplify.register.sampling import sample_scan
from smplify.register.scan import Scan
from smplify.register.scan_problem import frame_rows, scan_problem
from smplify.register.search import model_subset
from smplify.util.threads import torch_threads

__all__ = ["register_sequence", "list_sequence", "SequenceResult"]

_BODY = ("pose", "shape", "global_orient", "transl")


@dataclasses.dataclass
class SequenceResult:
    """Per-frame parameters ``pose (T, J-1, 3)``, ``global_orient``, ``transl`` ``(T, 3)``, one
    ``shape (S,)`` (``(T, S)`` frame by frame), ``vertices (T, V, 3)`` (registration frame, metres), the first frame's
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
    """Short stages from the previous frame's fit with the single-scan schedule's coarse, body
    and fine weights (the landmarks among them; the term sits out a frame without landmarks),
    closest points found at every evaluation."""
    coarse, body, fine = cfg.stages[-3], cfg.stages[-2], cfg.stages[-1]
    return tuple(dataclasses.replace(st, name=f"track_{st.name}", optimize=_BODY, iters=n, keep=0)
                 for st, n in ((coarse, 20), (body, 15), (fine, 10)))


def _frame_landmarks(frames: list, first, mode: str, warnings: list) -> list:
    """Per frame its landmarks: the first frame's as registered; with automatic landmarks every
    other frame detects its own (about 0.7 s CPU a frame). A track started from the previous
    fit alone, at the fine stage's weights, drifted off the body while staying over the cloud
    (the benchmark's 30-frame sparse walk: 12 mm v2v at frame 4, 99 mm at frame 30); with each
    frame's landmarks weighed as the coarse and body stages weigh them (:func:`_track_stages`)
    it stays at 12-34 mm (docs/tuning.md)."""
    out = [first]
    for f in frames[1:]:
        lm, notes = None, []
        if mode == "auto":
            lm = get_landmarks(f, mode, notes)
        out.append(lm)
        warnings.extend(n for n in notes if n not in warnings)
    return out


def register_sequence(scans: Sequence, *, config: RegisterConfig | None = None, units: str | None = None,
                      up: str | None = None, smooth: bool = True, smoothness: float = 0.05,
                      refine_iters: int = 30) -> SequenceResult:
    """Register a sequence of scans (paths or :class:`Scan` s) with one shape (see the module doc).

    Args:
        smooth: refine all frames together with one shape and the smoothness term (else: the
            frame-by-frame tracking, each frame its own shape).
        smoothness: weight of the ``smoothness`` term (keypoint accelerations) in the refinement.
        refine_iters: L-BFGS iterations of the refinement.
    """
    from smplify.body import load_body_model

    cfg = config or RegisterConfig()
    t0 = time.perf_counter()
    frames = [s if isinstance(s, Scan) else read_scan(s, units=units, up=up) for s in scans]
    if len(frames) < 2:
        raise InputFileError("a sequence needs at least two scans")
    body = load_body_model(cfg.body)
    with torch_threads(cfg.threads):
        warn: list = []
        lm = get_landmarks(frames[0], cfg.landmarks, warn)
        first = register_loaded(body, frames[0], dataclasses.replace(cfg, detail="off"), lm, {}, warn)
        priors = build_priors(body, cfg.priors)
        samples = [sample_scan(f, cfg.fit_points, cfg.dense_points, cfg.seed) for f in frames]
        midx = model_subset(body.num_vertices, cfg.model_points, cfg.seed)
        lms = _frame_landmarks(frames, lm, cfg.landmarks, warn)
        rows = [frame_rows([s], [f.viewpoint], [x], midx)
                for s, f, x in zip(samples, frames, lms)]
        track_cfg = fit_config(cfg, fixed_shape=tuple(body.shape_names) if smooth else ())
        p = {k: torch.as_tensor(v)[None].float() for k, v in first.params.items() if k != "offsets"}
        track = [dict(p)]
        for t in range(1, len(frames)):
            prob, _, _, _ = fit_hypotheses(body, scan_problem(rows[t], track[-1]), _track_stages(cfg), track_cfg, priors)
            track.append({k: v.clone() for k, v in prob.init.items()})
        t_track = time.perf_counter() - t0
        T = len(frames)
        fin = {k: torch.cat([tr[k] for tr in track]) for k in ("pose", "shape", "global_orient", "transl")}
        if smooth:
            fin["shape"] = track[0]["shape"].expand(T, -1).clone()
            seq_rows = frame_rows(samples, [f.viewpoint for f in frames], lms, midx)
            prob = scan_problem(seq_rows, fin, frames=T).with_data(**smoothness_data(T, (1.0, 0.0, 0.0, 0.0), None))
            fine = cfg.stages[-1]
            stage = ScanStage("sequence", _BODY, sigma_cm=fine.sigma_cm, rounds=1, iters=refine_iters,
                              weights={**dict(fine.weights), "smoothness": smoothness},
                              face_landmarks=fine.face_landmarks)
            prob, _, _, _ = fit_hypotheses(body, prob, (stage,), fit_config(cfg), priors)
            fin = {k: v.clone() for k, v in prob.init.items()}
        with torch.no_grad():
            verts = body(fin["pose"], fin["shape"], fin["global_orient"], fin["transl"], vertices=True).vertices.numpy()
    params = {k: v.numpy() for k, v in fin.items()}
    if smooth:
        params["shape"] = params["shape"][0]
    return SequenceResult(params, verts, first, {"track": round(t_track, 2), "total": round(time.perf_counter() - t0, 2)})
