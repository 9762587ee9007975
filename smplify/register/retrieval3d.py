"""Starting poses from 3D landmarks: the training corpus' poses whose keypoints best match them.

A closest-point fit lands in the basin of its starting pose, and the corpus' mean pose starts a
crouching or reaching body far from its basin. With landmarks (triangulated or given) every
corpus pose of :func:`smplify.fitting.retrieval.corpus_bank` (rest shape, keypoints of the
landmarks' layout) is aligned to them by the weighted similarity (Umeyama, batched over the
bank, :func:`roma.rigid_points_registration`) and scored by its weighted residual relative to
the landmarks' spread; the best distinct poses become hypotheses, each at its alignment.
"""

from __future__ import annotations

import roma
import torch

from smplify.fitting.retrieval import corpus_bank

__all__ = ["retrieve_poses"]


def retrieve_poses(body, layout: str, points: torch.Tensor, weight: torch.Tensor, n: int,
                   min_gap_cm: float = 5.0) -> list[tuple[torch.Tensor, float]]:
    """The ``n`` best ``(pose (J-1, 3), relative residual)`` of the corpus for landmarks ``points``
    ``(K, 3)`` with weights ``(K,)`` (0 = missing) in ``layout``; poses whose aligned keypoints
    are within ``min_gap_cm`` (mean) of a better one's are skipped. Empty without a corpus."""
    bank = corpus_bank(body, layout)
    if bank is None or n <= 0 or float(weight.sum()) <= 0:
        return []
    poses, kp = bank
    N = len(poses)
    w = (weight.float() / weight.sum()).expand(N, -1)
    Y = points.float().expand(N, -1, -1)
    R, t, s = roma.rigid_points_registration(kp, Y, w, compute_scaling=True)
    aligned = s[:, None, None] * kp @ R.transpose(-1, -2) + t[:, None]
    c = (w[0, :, None] * points).sum(0)
    spread = (w[0] * ((points - c) ** 2).sum(-1)).sum().clamp_min(1e-9)
    res = (w * ((aligned - Y) ** 2).sum(-1)).sum(-1) / spread
    out, picked = [], []
    for i in torch.argsort(res).tolist():
        a = aligned[i]
        if any(float((w[0] * (a - b).norm(dim=-1)).sum()) * 100 < min_gap_cm for b in picked):
            continue
        out.append((poses[i], float(res[i])))
        picked.append(a)
        if len(out) == n:
            break
    return out
