"""A registration as a :class:`~smplify.fitting.problem.FitProblem`: the scan's data rows
(:mod:`smplify.fitting.scan_data`) for every hypothesis of every frame.

Rows are unit-major: unit ``u`` (a hypothesis of a scan, or a whole sequence) holds the ``T``
frames ``u*T .. u*T+T-1``, so row ``b`` shows frame ``b % T``. Rows of one frame hold the same
tensors' values (the terms build one KD-tree per frame, by ``scan_frame``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from smplify.fitting.problem import FitProblem

__all__ = ["LANDMARK_LAYOUT", "frame_rows", "scan_problem", "with_round"]

#: the layout of 3D landmarks (the bundled detector's, so automatic landmarks need no mapping)
LANDMARK_LAYOUT = "blazepose33"
#: its face points (nose, eyes, ears, mouth), weighted by ``ScanStage.face_landmarks``
FACE_LANDMARKS = slice(0, 11)


def _pad(arrays: Sequence[np.ndarray], repeat: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """``(T, N, 3)`` the arrays padded to the longest (zeros, or the first row repeated) and
    ``(T, N)`` 1 on real rows."""
    N = max(len(a) for a in arrays)
    out = np.zeros((len(arrays), N, 3), np.float32)
    w = np.zeros((len(arrays), N), np.float32)
    for t, a in enumerate(arrays):
        out[t, :len(a)] = a
        if repeat and len(a) < N:
            out[t, len(a):] = a[:1]
        w[t, :len(a)] = 1.0
    return torch.from_numpy(out), torch.from_numpy(w)


def frame_rows(samples: Sequence, viewpoints: Sequence, landmarks: Sequence | None, model_idx: torch.Tensor) -> dict:
    """One row per frame (``T`` of them) of every scan datum (:mod:`smplify.fitting.scan_data`).

    Args:
        samples: per frame a :class:`~smplify.register.sampling.ScanSamples`.
        viewpoints: per frame a sensor position ``(3,)`` or ``None``.
        landmarks: per frame :class:`~smplify.register.landmarks.Landmarks` or ``None``; ``None``
            or all ``None``: no landmark rows.
        model_idx: ``(M,)`` the model-to-scan term's vertices.
    """
    T = len(samples)
    pts, pw = _pad([s.fit_points for s in samples], repeat=False)
    dense, _ = _pad([s.dense_points for s in samples], repeat=True)
    normals, _ = _pad([s.dense_normals for s in samples], repeat=True)
    view = torch.tensor(np.stack([np.full(3, np.nan) if v is None else np.asarray(v, np.float64)
                                  for v in viewpoints]), dtype=torch.float32)
    rows = {"scan_points": pts, "scan_point_weight": pw, "scan_dense": dense, "scan_dense_normals": normals,
            "scan_frame": torch.arange(T), "scan_viewpoint": view,
            "scan_model_index": model_idx[None].expand(T, -1).clone(),
            "scan_outside_weight": torch.ones(T), "scan_inside_weight": torch.ones(T),
            "scan_sigma_cm": torch.ones(T), "scan_live": torch.zeros(T, dtype=torch.bool)}
    if landmarks is not None and any(x is not None for x in landmarks):
        K = next(x for x in landmarks if x is not None).points.shape[0]
        lm, lw = torch.zeros(T, K, 3), torch.zeros(T, K)
        for t, x in enumerate(landmarks):
            if x is not None:
                lm[t] = torch.as_tensor(x.points, dtype=torch.float32)
                lw[t] = torch.as_tensor(x.weight, dtype=torch.float32)
        rows |= {"scan_landmarks": lm, "scan_landmark_weight": lw, "scan_landmark_base": lw.clone()}
        cues = [x if x is not None and x.bone_dir is not None else None for x in landmarks]
        if any(c is not None for c in cues):
            E = next(c for c in cues if c is not None).bone_dir.shape[0]
            bd, bc = torch.zeros(T, E, 3), torch.zeros(T, E)
            for t, c in enumerate(cues):
                if c is not None:
                    bd[t], bc[t] = torch.as_tensor(c.bone_dir), torch.as_tensor(c.bone_conf)
            rows |= {"scan_bone_dir": bd, "scan_bone_conf": bc}
    return rows


def scan_problem(rows: dict, init: dict, frames: int = 1) -> FitProblem:
    """The problem of ``U = len(init["transl"]) / frames`` units over the frames of ``rows``.

    Args:
        rows: :func:`frame_rows` (``T = frames`` rows each).
        init: ``pose (U*T, J-1, 3)``, ``shape (U*T, S)``, ``global_orient``, ``transl`` ``(U*T, 3)``.
        frames: ``T``; with more than one, the frames of a unit share one shape.
    """
    B = int(init["transl"].shape[0])
    pick = torch.arange(B) % frames
    data = {k: v[pick] for k, v in rows.items()}
    prob = FitProblem(LANDMARK_LAYOUT, data, {k: v.float() for k, v in init.items()})
    return prob.grouped(frames, share_shape=True) if frames > 1 else prob


def with_round(prob: FitProblem, stage) -> FitProblem:
    """``prob`` with the round rows of the scan ``stage`` (:class:`~smplify.register.config.ScanStage`):
    its Geman-McClure scale, side weights, face landmark weight and whether correspondences are
    found once or at every evaluation."""
    B = prob.batch
    N, M = prob.data["scan_points"].shape[1], prob.data["scan_model_index"].shape[1]
    n = min(stage.points, N) if stage.points > 0 else N
    m = min(stage.model_points, M) if stage.model_points > 0 else M
    extra = {}
    if "scan_landmark_base" in prob.data:
        w = prob.data["scan_landmark_base"].clone()
        w[:, FACE_LANDMARKS] *= float(stage.face_landmarks)
        extra["scan_landmark_weight"] = w
    return prob.with_data(**extra, scan_sigma_cm=torch.full((B,), float(stage.sigma_cm)),
                          scan_point_count=torch.full((B,), n), scan_model_count=torch.full((B,), m),
                          scan_live=torch.full((B,), bool(stage.live)),
                          scan_outside_weight=torch.full((B,), float(stage.outside_weight)),
                          scan_inside_weight=torch.full((B,), float(stage.inside_weight)))
