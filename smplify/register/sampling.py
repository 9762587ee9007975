"""The scan's points as the energies use them: even samples, normals, per-point weights.

A mesh is sampled by area (``trimesh.sample.sample_surface``, seeded), so a scanner's dense
patches do not outweigh sparse ones; a cloud is thinned on a voxel grid first for the same
reason. Clouds without normals get them from a principal-component fit to each point's
neighbours (cKDTree), turned to face the sensor (single view) or away from the body's vertical
axis (all around).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from smplify.register.scan import Scan

__all__ = ["ScanSamples", "sample_scan", "estimate_normals", "voxel_thin"]


@dataclasses.dataclass
class ScanSamples:
    """Points drawn from a scan (registration frame, metres).

    Attributes:
        fit_points: ``(N, 3)`` the scan-to-model term's points.
        dense_points: ``(Nd, 3)`` the model-to-scan term's targets (denser).
        dense_normals: ``(Nd, 3)`` their unit normals.
        spacing: median distance between neighbouring dense points, metres.
    """

    fit_points: np.ndarray
    dense_points: np.ndarray
    dense_normals: np.ndarray
    spacing: float


def voxel_thin(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices of one point per occupied ``voxel``-sized cell (the first met)."""
    keys = np.floor((points - points.min(0)) / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def estimate_normals(points: np.ndarray, viewpoint: np.ndarray | None = None, k: int = 12) -> np.ndarray:
    """``(N, 3)`` unit normals by local PCA, oriented towards ``viewpoint`` or outwards from the
    vertical (+y) axis through the centroid."""
    k = min(k, len(points))
    _, nn = cKDTree(points).query(points, k=k)
    nb = points[nn] - points[nn].mean(1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    n = vecs[:, :, 0]
    if viewpoint is not None:
        out = viewpoint[None] - points
    else:
        c = points.mean(0)
        out = points - c
        out[:, 1] = 0.0
    n *= np.where((n * out).sum(1) < 0, -1.0, 1.0)[:, None]
    return n


def sample_scan(scan: Scan, n_fit: int = 3000, n_dense: int = 12000, seed: int = 0) -> ScanSamples:
    """Draw the energies' points from ``scan`` (deterministic for a ``seed``)."""
    rng = np.random.default_rng(seed)
    if scan.is_mesh:
        import trimesh

        m = trimesh.Trimesh(scan.points, scan.faces, process=False, validate=False)
        dense, fi = trimesh.sample.sample_surface(m, n_dense, seed=seed)
        normals = m.face_normals[fi]
        if scan.viewpoint is not None:
            normals *= np.where(((scan.viewpoint - dense) * normals).sum(1) < 0, -1.0, 1.0)[:, None]
        fit = dense[rng.choice(len(dense), min(n_fit, len(dense)), replace=False)]
    else:
        pts = scan.points
        voxel = 0.005
        idx = voxel_thin(pts, voxel)
        while len(idx) > 3 * n_dense:
            voxel *= 1.5
            idx = voxel_thin(pts, voxel)
        if len(idx) > n_dense:
            idx = np.sort(rng.choice(idx, n_dense, replace=False))
        dense = pts[idx]
        normals = scan.normals[idx] if scan.normals is not None else estimate_normals(dense, scan.viewpoint)
        fit = dense[rng.choice(len(dense), min(n_fit, len(dense)), replace=False)]
    d, _ = cKDTree(dense).query(dense, k=2)
    return ScanSamples(np.ascontiguousarray(fit), np.ascontiguousarray(dense),
                       np.ascontiguousarray(normals / np.linalg.norm(normals, axis=1, keepdims=True).clip(1e-12)),
                       float(np.median(d[:, 1])))
