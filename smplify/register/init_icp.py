"""The rigid start of a registration: similarity ICP from several orientations at once.

Closest-point ICP alone explains a hand by the waist and stops in the nearest local minimum, so
the search starts from ``H`` orientations about the up axis (and from the automatic or given
landmarks' Procrustes alignment, when there are landmarks), all iterated as one batch. Each
iteration takes correspondences both ways (every model point's nearest scan point and every scan
point's nearest model point, each trimmed to its closest ``keep`` fraction; model points a
single-view sensor cannot see left out), then the weighted Umeyama similarity of all pairs
(:func:`roma.rigid_points_registration`). The scale it finds sets the body's height before the
fit (:func:`height_for_scale`).
"""

from __future__ import annotations

import math

import numpy as np
import roma
import torch
from scipy.spatial import cKDTree

from smplify.fitting.visibility import visible_from

__all__ = ["yaw_starts", "similarity_icp", "procrustes", "height_for_scale", "yaw_similarity"]


def yaw_starts(n: int) -> torch.Tensor:
    """``(n, 3, 3)`` rotations by ``2 pi k / n`` about +y (the body facing +z turned about up)."""
    yaw = torch.arange(n, dtype=torch.float32) * (2 * math.pi / n)
    return roma.rotvec_to_rotmat(torch.stack([torch.zeros(n), yaw, torch.zeros(n)], 1))


def procrustes(src: np.ndarray, dst: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(R (3, 3), t (3,), s)`` minimising ``sum w |s R src + t - dst|^2`` (Umeyama)."""
    R, t, s = roma.rigid_points_registration(torch.as_tensor(src, dtype=torch.float64)[None],
                                             torch.as_tensor(dst, dtype=torch.float64)[None],
                                             torch.as_tensor(weight, dtype=torch.float64)[None],
                                             compute_scaling=True)
    return R[0].numpy(), t[0].numpy(), float(s[0])


def yaw_similarity(src: np.ndarray, dst: np.ndarray, w: np.ndarray,
                   scaling: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R (H, 3, 3), t (H, 3), s (H,))`` minimising ``sum w |s R src + t - dst|^2`` over turns
    ``R`` about +y only (weighted Umeyama in the ground plane), for ``src``, ``dst`` ``(H, P, 3)``,
    ``w`` ``(H, P)``. A scan's up axis is known, and a full rotation let the closest-point pairs
    tip the body over (a start 50-140 degrees from the scan's facing after 15 iterations)."""
    wn = w / np.maximum(w.sum(1, keepdims=True), 1e-12)
    cs, cd = np.einsum("hp,hpk->hk", wn, src), np.einsum("hp,hpk->hk", wn, dst)
    p, d = src - cs[:, None], dst - cd[:, None]
    a = np.einsum("hp,hp->h", wn, d[..., 0] * p[..., 0] + d[..., 2] * p[..., 2])
    b = np.einsum("hp,hp->h", wn, d[..., 0] * p[..., 2] - d[..., 2] * p[..., 0])
    th = np.arctan2(b, a)
    c, sn = np.cos(th), np.sin(th)
    R = np.zeros((len(th), 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, sn, 1.0, -sn, c
    s = np.ones(len(th))
    if scaling:
        rp = np.einsum("hij,hpj->hpi", R, p)
        s = np.einsum("hp,hp->h", wn, (d * rp).sum(-1)) / np.maximum(np.einsum("hp,hp->h", wn, (p * p).sum(-1)), 1e-12)
    return R, cd - s[:, None] * np.einsum("hij,hj->hi", R, cs), s


def _trim(d: np.ndarray, keep: float) -> np.ndarray:
    return (d <= np.quantile(d, keep)).astype(np.float64) if len(d) else d


def similarity_icp(model: np.ndarray, model_normals: np.ndarray, scan: np.ndarray, R0: np.ndarray,
                   *, viewpoint: np.ndarray | None = None, iters: int = 15, keep: float = 0.85,
                   scaling: bool = True, upright: bool = False, t0: np.ndarray | None = None,
                   s0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Align ``model`` points to ``scan`` from ``H`` starting rotations.

    Args:
        model: ``(M, 3)`` model points (model frame, metres). model_normals: ``(M, 3)``.
        scan: ``(N, 3)`` scan points. R0: ``(H, 3, 3)`` starting rotations.
        viewpoint: sensor position of a single-view scan, or ``None``.
        scaling: estimate a scale (else 1). upright: turn about +y only (:func:`yaw_similarity`).
            t0, s0: ``(H, 3)``, ``(H,)`` starts (default: the
            centroids matched, scale 1).
    Returns:
        ``(R (H, 3, 3), t (H, 3), s (H,), rms (H,))`` with ``scan ~ s R model + t``; ``rms`` the
        trimmed bidirectional residual, metres.
    """
    H = len(R0)
    R = np.array(R0, np.float64)
    s = np.ones(H) if s0 is None else np.array(s0, np.float64)
    t = (scan.mean(0)[None] - np.einsum("hij,j->hi", R, model.mean(0)) * s[:, None]) if t0 is None else np.array(t0)
    tree = cKDTree(scan)
    rms = np.zeros(H)
    for _ in range(iters):
        src, dst, wts = [], [], []
        for h in range(H):
            X = s[h] * model @ R[h].T + t[h]
            w_m = np.ones(len(model))
            if viewpoint is not None:
                w_m = visible_from(X, model_normals @ R[h].T, viewpoint).astype(np.float64)
            d_m, j = tree.query(X)
            w_m = w_m * _trim(d_m, keep)
            d_s, i = cKDTree(X).query(scan)
            w_s = _trim(d_s, keep)
            src.append(np.concatenate([model, model[i]]))
            dst.append(np.concatenate([scan[j], scan]))
            wts.append(np.concatenate([w_m / max(w_m.sum(), 1), w_s / max(w_s.sum(), 1)]))
            rms[h] = math.sqrt(0.5 * ((w_m * d_m ** 2).sum() / max(w_m.sum(), 1) + (w_s * d_s ** 2).sum() / max(w_s.sum(), 1)))
        if upright:
            R, t, sn = yaw_similarity(np.stack(src), np.stack(dst), np.stack(wts), scaling)
            s = sn.clip(0.5, 2.0) if scaling else s
            if scaling:  # t for the clipped scale
                t = t + (sn - s)[:, None] * np.einsum("hij,hj->hi", R, np.einsum("hp,hpk->hk", np.stack(wts), np.stack(src))
                                                       / np.stack(wts).sum(1)[:, None])
            continue
        src_t, dst_t, w_t = (torch.as_tensor(np.stack(a)) for a in (src, dst, wts))
        if scaling:
            Rn, tn, sn = roma.rigid_points_registration(src_t, dst_t, w_t, compute_scaling=True)
            s = sn.numpy().clip(0.5, 2.0)
        else:
            Rn, tn = roma.rigid_points_registration(src_t, dst_t, w_t)
        R, t = Rn.numpy(), tn.numpy()
        if scaling:  # t for the clipped scale: match the weighted centroids
            cs = (w_t[..., None] * src_t).sum(1).numpy() / w_t.sum(1, keepdim=True).numpy()
            cd = (w_t[..., None] * dst_t).sum(1).numpy() / w_t.sum(1, keepdim=True).numpy()
            t = cd - s[:, None] * np.einsum("hij,hj->hi", R, cs)
    return R, t, s, rms


def height_for_scale(body, shape: torch.Tensor, scale: float) -> torch.Tensor:
    """``shape`` ``(S,)`` with its ``height`` parameter set so the rest mesh is ``scale`` times as
    tall, clamped to the inner 90 % of the parameter's range (a bounded parameter starting at its
    bound has no gradient in the fitter's sigmoid parametrisation, so it could never come back);
    unchanged for a model without one."""
    if "height" not in body.shape_names:
        return shape
    k = body.shape_names.index("height")
    lo, hi = float(body.shape_low[k]), float(body.shape_high[k])
    margin = 0.05 * (hi - lo)
    grid = torch.linspace(lo + margin, hi - margin, 11)
    shapes = shape[None].repeat(len(grid), 1)
    shapes[:, k] = grid
    with torch.no_grad():
        z = torch.zeros(len(grid), 3)
        v = body(torch.zeros(len(grid), body.num_pose_joints, 3), shapes, z, z, vertices=True).vertices
    heights = (v[..., 1].amax(1) - v[..., 1].amin(1)).numpy()
    cur = float(np.interp(float(shape[k]), grid.numpy(), heights))
    want = np.clip(scale * cur, heights.min(), heights.max())
    out = shape.clone()
    out[k] = float(np.interp(want, heights, grid.numpy()))
    return out
