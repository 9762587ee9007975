"""Something the renderer can draw for a scan, and the virtual cameras that look at it.

A mesh scan is drawn as it is. A point cloud becomes one small square splat per point, in the
plane of the point's normal, so the renderer shades it like a surface (the bundled detector
needs a shaded body, not a flat silhouette). Cameras (:func:`ring_cameras`) stand around the
scan at its mid-height, looking at it horizontally, far enough for the whole person to fill
about 85 % of the picture's height. Conventions: registration frame metres, +y up; cameras in
OpenCV axes (x right, y down, z forward).
"""

from __future__ import annotations

import math

import numpy as np

from smplify.camera import Camera
from smplify.register.sampling import estimate_normals, voxel_thin
from smplify.register.scan import Scan

__all__ = ["scan_render_mesh", "splat_mesh", "look_at", "ring_cameras", "to_camera"]


def splat_mesh(points: np.ndarray, normals: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Square splats (``2 half`` wide, two triangles each) in each point's tangent plane."""
    a = np.where(np.abs(normals[:, 1:2]) < 0.9, np.array([[0.0, 1.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    t1 = np.cross(normals, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True).clip(1e-12)
    t2 = np.cross(normals, t1)
    c = points[:, None, :] + half * (np.array([-1, 1, 1, -1])[None, :, None] * t1[:, None]
                                     + np.array([-1, -1, 1, 1])[None, :, None] * t2[:, None])
    base = 4 * np.arange(len(points))[:, None]
    faces = np.concatenate([base + np.array([0, 1, 2]), base + np.array([0, 2, 3])], 0)
    return c.reshape(-1, 3), faces


def scan_render_mesh(scan: Scan, max_points: int = 15000) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (V, 3), faces (F, 3))`` to draw ``scan`` with; a cloud's splats are kept on the
    scan for its next picture (the landmark views, then the report: 0.05-0.1 s each), until its
    points or normals are replaced (turned over)."""
    if scan.is_mesh:
        return scan.points, scan.faces
    kept = getattr(scan, "_splats", None)
    if kept is not None and kept[0] is scan.points and kept[1] is scan.normals and kept[2] == max_points:
        return kept[3]
    out = _splats(scan, max_points)
    scan._splats = (scan.points, scan.normals, max_points, out)
    return out


def _splats(scan: Scan, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    pts = scan.points
    idx = np.arange(len(pts))
    voxel = 0.004
    while len(idx) > max_points:
        voxel *= 1.4
        idx = voxel_thin(pts, voxel)
    p = pts[idx]
    n = scan.normals[idx] if scan.normals is not None else estimate_normals(p, scan.viewpoint)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(p).query(p, k=min(5, len(p)))
    half = 0.75 * float(np.median(d[:, -1])) if len(p) > 4 else 0.01
    return splat_mesh(p, n, max(half, 0.003))


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """``(3, 3)`` rotation world -> OpenCV camera at ``eye`` looking at ``target``."""
    z = np.asarray(target, np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(-np.asarray(up, np.float64), z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(np.array([0.0, 0.0, 1.0]), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def ring_cameras(points: np.ndarray, n: int, width: int = 300, height: int = 400, fov_deg: float = 40.0,
                 start_deg: float = 0.0) -> list[tuple[Camera, np.ndarray, np.ndarray]]:
    """``n`` cameras evenly around the scan: ``[(camera, R world->camera (3, 3), eye (3,))]``."""
    lo, hi = np.percentile(points, [1, 99], axis=0)
    centre = 0.5 * (lo + hi)
    cam = Camera.from_fov(width, height, fov_deg)
    extent = max(hi[1] - lo[1], 0.5 * max(hi[0] - lo[0], hi[2] - lo[2]))
    dist = 0.5 * extent / 0.85 * cam.fy / (0.5 * height) + 0.5 * max(hi[0] - lo[0], hi[2] - lo[2])
    out = []
    for k in range(n):
        a = math.radians(start_deg) + 2 * math.pi * k / n
        eye = centre + dist * np.array([math.sin(a), 0.0, math.cos(a)])
        out.append((cam, look_at(eye, centre), eye))
    return out


def to_camera(points: np.ndarray, R: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """World points -> camera coordinates of a camera ``(R, eye)``."""
    return (np.asarray(points, np.float64) - eye) @ R.T
