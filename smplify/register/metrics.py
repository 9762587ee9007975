"""Surface distances between a scan and a fit, in millimetres, for results and benchmarks.

- :func:`scan_to_fit_mm`: each scan point to the closest point of the fit's surface (closest
  points on triangles, :mod:`smplify.fitting.proximity`), in chunks, no gradient;
- :func:`fit_to_scan_mm`: each fit vertex to its nearest scan point (cKDTree);
- :func:`summary`: ``mean``, ``median``, ``p90`` of finite values.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from smplify.fitting.proximity import candidate_triangles, point_to_surface_d2, vertex_faces

__all__ = ["scan_to_fit_mm", "fit_to_scan_mm", "summary"]


def scan_to_fit_mm(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 20000) -> np.ndarray:
    """``(N,)`` mm: each of ``points`` ``(N, 3)`` to the mesh ``(vertices, faces)`` (metres)."""
    vf = vertex_faces(faces, len(vertices))
    # the distances in float32 (2.5x faster than float64; under 0.001 mm apart at a body's scale,
    # and the residuals are stored as float32); the candidates from float64 coordinates
    v = torch.as_tensor(vertices, dtype=torch.float32)[None]
    f = torch.as_tensor(faces, dtype=torch.long)
    out = []
    with torch.no_grad():
        for a in range(0, len(points), chunk):
            p = np.asarray(points[a:a + chunk], np.float64)
            cand = torch.from_numpy(candidate_triangles(p, vertices, None, 3, vf))[None]
            d2 = point_to_surface_d2(torch.from_numpy(p.astype(np.float32)), v, f, cand).d2
            out.append(np.sqrt(d2[0].numpy().astype(np.float64)) * 1000.0)
    return np.concatenate(out) if out else np.zeros(0)


def fit_to_scan_mm(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(V,)`` mm: each vertex to its nearest scan point."""
    return cKDTree(points).query(vertices)[0] * 1000.0


def summary(mm: np.ndarray) -> dict:
    m = np.asarray(mm, np.float64)
    m = m[np.isfinite(m)]
    if not len(m):
        return {"mean": None, "median": None, "p90": None}
    return {"mean": round(float(m.mean()), 2), "median": round(float(np.median(m)), 2),
            "p90": round(float(np.percentile(m, 90)), 2)}
