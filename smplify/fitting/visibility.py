"""Which model vertices a single-view sensor could see: facing it and in front in a coarse z-buffer.

The model-to-scan term may only pull vertices the scan could have measured: a depth camera
never sees the back of the body, nor an arm's far side. A vertex is visible when its normal
faces the viewpoint and its distance is within ``slack`` of the nearest vertex in its cell of a
small angular grid around the viewing direction (numpy, ``np.minimum.at``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["visible_from"]


def visible_from(vertices: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray, cell: float = 0.02,
                 slack: float = 0.04) -> np.ndarray:
    """``(V,)`` bool: vertices a sensor at ``viewpoint`` sees (metres; ``cell`` is the z-buffer's
    cell size at the body's distance, ``slack`` the depth tolerance)."""
    rel = vertices - viewpoint[None]
    dist = np.linalg.norm(rel, axis=1).clip(1e-9)
    facing = (normals * -rel).sum(1) > 0
    axis = rel.mean(0)
    axis /= np.linalg.norm(axis).clip(1e-12)
    # an orthonormal frame around the viewing axis; cells subtend cell/mean-distance radians
    a = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(axis, a)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    z = rel @ axis
    ang = cell / max(float(np.mean(dist)), 1e-6)
    iu = np.floor((rel @ u) / z.clip(1e-6) / ang).astype(np.int64)
    iw = np.floor((rel @ w) / z.clip(1e-6) / ang).astype(np.int64)
    iu -= iu.min()
    iw -= iw.min()
    key = iu * (iw.max() + 1) + iw
    zbuf = np.full(key.max() + 1, np.inf)
    np.minimum.at(zbuf, key, np.where(z > 0, z, np.inf))
    return facing & (z > 0) & (z <= zbuf[key] + slack)
