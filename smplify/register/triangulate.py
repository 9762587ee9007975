"""Triangulate named 2D keypoints seen in several calibrated views, robustly to left/right swaps.

A 2D detector run on renders from behind often labels the body's left as right. For each view
but the first, both labellings are tried (``2^(n-1)`` combinations, each one batched linear
triangulation, DLT) and the one with the smallest robust reprojection error wins. Views whose
point lands far from the point's reprojection are then dropped for that point and it is
triangulated again. Whether the chosen labelling as a whole is mirrored is settled by the body
itself in :mod:`smplify.register.landmarks_auto` (the nose is in front of the ears).
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["projection_matrix", "dlt", "reprojection_error", "triangulate_views"]


def projection_matrix(K: np.ndarray, R: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """``(3, 4)`` ``K [R | -R eye]``."""
    return K @ np.hstack([R, (-R @ eye)[:, None]])


def dlt(P: np.ndarray, uv: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted linear triangulation of ``K`` points: ``P (V, 3, 4)``, ``uv (V, K, 2)``, ``w (V, K)``
    -> ``(K, 3)`` (NaN where fewer than two views have weight)."""
    rows = np.concatenate([uv[..., :1] * P[:, None, 2] - P[:, None, 0],
                           uv[..., 1:] * P[:, None, 2] - P[:, None, 1]], 0)    # (2V, K, 4)
    rows = rows * np.concatenate([w, w], 0)[..., None]
    A = np.transpose(rows, (1, 0, 2))                                           # (K, 2V, 4)
    _, _, vt = np.linalg.svd(A)
    X = vt[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = X[:, :3] / X[:, 3:]
    out[((w > 0).sum(0) < 2) | ~np.isfinite(out).all(1)] = np.nan
    return out


def reprojection_error(P: np.ndarray, X: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``(V, K)`` pixel distances of the projections of ``X (K, 3)`` to ``uv (V, K, 2)``."""
    Xh = np.concatenate([X, np.ones((len(X), 1))], 1)
    q = np.einsum("vij,kj->vki", P, Xh)
    with np.errstate(divide="ignore", invalid="ignore"):
        proj = q[..., :2] / q[..., 2:]
    return np.linalg.norm(proj - uv, axis=-1)


def triangulate_views(P: np.ndarray, uv: np.ndarray, conf: np.ndarray, flip: np.ndarray,
                      max_err_px: float, min_conf: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate with per-view left/right relabelling.

    Args:
        P: ``(V, 3, 4)`` projections. uv: ``(V, K, 2)`` pixels. conf: ``(V, K)``.
        flip: ``(K,)`` the left/right partner of each keypoint.
        max_err_px: reprojection error beyond which a view's point is an outlier.
        min_conf: points below this confidence are not used.
    Returns:
        ``(X (K, 3) NaN where unknown, n_views (K,) views used, swapped (V,) bool)``.
    """
    V = len(P)
    w0 = np.where(conf >= min_conf, conf, 0.0)
    best = None
    for combo in itertools.product((False, True), repeat=V - 1):
        sw = np.array((False,) + combo)
        uvc = np.where(sw[:, None, None], uv[:, flip], uv)
        wc = np.where(sw[:, None], w0[:, flip], w0)
        X = dlt(P, uvc, wc)
        err = reprojection_error(P, np.nan_to_num(X), uvc)
        cost = float((wc * np.minimum(err, max_err_px) ** 2).sum() / max(wc.sum(), 1e-9))
        cost += float(np.isnan(X).any(1).sum()) * max_err_px ** 2 * 0.1
        if best is None or cost < best[0]:
            best = (cost, sw, uvc, wc)
    _, sw, uvc, wc = best
    for _ in range(2):
        X = dlt(P, uvc, wc)
        err = reprojection_error(P, np.nan_to_num(X), uvc)
        wc = np.where(err > max_err_px, 0.0, wc)
    X = dlt(P, uvc, wc)
    return X, (wc > 0).sum(0), sw
