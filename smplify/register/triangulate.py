"""Triangulate named 2D keypoints seen in several calibrated views, robustly to left/right swaps.

A 2D detector run on renders from behind often labels the body's left as right. For each view
but the first, both labellings are tried (``2^(n-1)`` combinations, each one batched linear
triangulation, DLT) and the one with the smallest robust reprojection error wins. Each point is
triangulated from the largest set of views that agree on it (every pair of views tried, the
others tested against the pair's point), so one view read wrong drops out instead of pulling
every view's point off. Whether the chosen labelling as a whole is mirrored is settled by the body
itself in :mod:`smplify.register.landmarks_auto` (the nose is in front of the ears).
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["projection_matrix", "dlt", "reprojection_error", "consensus", "triangulate_views"]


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


def _pair_masks(V: int) -> np.ndarray:
    """``(V (V-1) / 2, V)`` 0/1 masks of every pair of views."""
    pairs = list(itertools.combinations(range(V), 2))
    m = np.zeros((len(pairs), V))
    for i, (a, b) in enumerate(pairs):
        m[i, [a, b]] = 1.0
    return m


def consensus(P: np.ndarray, uv: np.ndarray, w: np.ndarray, max_err_px: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Per point, the largest set of views that agree (RANSAC over view pairs), refitted.

    One wrong detection (a body read upside down in one render) spoils a least-squares fit of
    every view and, after it, every view's reprojection test; a pair of agreeing views does
    not. Returns ``(X (K, 3) NaN where under two views agree, w (V, K) inlier weights, cost)``
    where ``cost`` is the truncated squared reprojection error, missing points charged in full.
    """
    M = _pair_masks(len(P))
    Xp = np.stack([dlt(P, uv, w * m[:, None]) for m in M])                       # (Q, K, 3)
    err = np.stack([reprojection_error(P, np.nan_to_num(x), uv) for x in Xp])   # (Q, V, K)
    inl = (err < max_err_px) & (w > 0)[None] & np.isfinite(Xp).all(-1)[:, None]
    score = (inl * w[None]).sum(1) - 1e-3 * (np.minimum(err, max_err_px) ** 2 * inl).sum(1) / max_err_px ** 2
    best = score.argmax(0)                                                       # (K,)
    K = uv.shape[1]
    wi = np.where(inl[best, :, np.arange(K)].T, w, 0.0)
    for _ in range(2):
        X = dlt(P, uv, wi)
        e = reprojection_error(P, np.nan_to_num(X), uv)
        wi = np.where(e < max_err_px, wi, 0.0)
    X = dlt(P, uv, wi)
    e = reprojection_error(P, np.nan_to_num(X), uv)
    cost = float((w * np.minimum(np.where(wi > 0, e, max_err_px), max_err_px) ** 2).sum())
    return X, wi, cost


def triangulate_views(P: np.ndarray, uv: np.ndarray, conf: np.ndarray, flip: np.ndarray,
                      max_err_px: float, min_conf: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate with per-view left/right relabelling and per-point view consensus.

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
        X, wi, cost = consensus(P, uvc, wc, max_err_px)
        if best is None or cost < best[0]:
            best = (cost, sw, X, wi)
    _, sw, X, wi = best
    return X, (wi > 0).sum(0), sw
