"""Colour transfer from a coloured scan to the fit's vertices.

Each fit vertex takes the inverse-distance-weighted colour of its ``k`` nearest scan points
(cKDTree); vertices with no scan point within ``max_dist`` (a hole, the unseen back of a
single-view scan) take the mean colour of the nearest coloured vertices instead, so the mesh
has no black patches. Colours are RGB in [0, 1].
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["transfer_colors"]


def transfer_colors(vertices: np.ndarray, points: np.ndarray, colors: np.ndarray, k: int = 4,
                    max_dist: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """``(colors (V, 3) float32, covered (V,) bool)`` for fit ``vertices`` from a coloured scan."""
    d, j = cKDTree(points).query(vertices, k=min(k, len(points)))
    d, j = d.reshape(len(vertices), -1), j.reshape(len(vertices), -1)
    w = 1.0 / np.maximum(d, 1e-4)
    out = (colors[j] * w[..., None]).sum(1) / w.sum(1, keepdims=True)
    covered = d[:, 0] <= max_dist
    if covered.any() and not covered.all():
        _, near = cKDTree(vertices[covered]).query(vertices[~covered], k=min(8, int(covered.sum())))
        out[~covered] = out[covered][near.reshape(int((~covered).sum()), -1)].mean(1)
    return out.astype(np.float32), covered
