"""The registration's report picture: scan and fit from the front and the side, and a residual
heat map.

Panels (each rendered by :mod:`smplify.render`, one depth buffer per panel, so where the fit
shows through the scan it is in front of it): (1) scan (grey) and fit (blue) from the fit's own
front, (2) the same from its left side, (3) the fit coloured by each vertex's distance to the
scan, 0 (blue) to ``max_mm`` (red), in bands (the renderer draws one colour per mesh, so the
heat map is the fit's faces grouped by the band of their mean residual). A title line gives
the figures.
"""

from __future__ import annotations

import math
import warnings

import cv2

import numpy as np

from smplify.register.render_mesh import look_at, scan_render_mesh, to_camera
from smplify.register.scan import Scan

__all__ = ["report_picture", "BANDS"]

#: residual bands of the heat map
BANDS = 8
_FIT = (0.35, 0.55, 0.95)
_SCAN = (0.80, 0.78, 0.74)


def _band_colors(n: int) -> list[tuple[float, float, float]]:
    cm = cv2.applyColorMap(np.linspace(0, 255, n).astype(np.uint8)[:, None], cv2.COLORMAP_TURBO)[:, 0]
    return [tuple(float(c) / 255.0 for c in bgr[::-1]) for bgr in cm]


def _camera_for(points: np.ndarray, front: np.ndarray, side_deg: float, width: int, height: int):
    from smplify.camera import Camera

    lo, hi = np.percentile(points, [0.5, 99.5], axis=0)
    centre = 0.5 * (lo + hi)
    cam = Camera.from_fov(width, height, 35.0)
    extent = max(hi[1] - lo[1], 0.6 * np.linalg.norm(hi[[0, 2]] - lo[[0, 2]]))
    dist = 0.5 * extent / 0.9 * cam.fy / (0.5 * height) + 0.6 * np.linalg.norm(hi[[0, 2]] - lo[[0, 2]])
    f = np.array([front[0], 0.0, front[2]])
    f = f / max(np.linalg.norm(f), 1e-9)
    a = math.radians(side_deg)
    d = np.array([f[0] * math.cos(a) + f[2] * math.sin(a), 0.0, -f[0] * math.sin(a) + f[2] * math.cos(a)])
    eye = centre + dist * d
    return cam, look_at(eye, centre), eye


def _panel(renderer, meshes, cam, R, eye) -> np.ndarray:
    from smplify.render.scene import RenderScene, SceneMesh

    scene = RenderScene(tuple(SceneMesh(to_camera(v, R, eye), f, c) for v, f, c in meshes if len(f)), cam,
                        light_dir=(-0.25, -0.45, -0.85), ambient=0.35)
    o = renderer.render(scene)
    img = o.color + 1.0 * (1.0 - o.coverage[..., None])
    return (np.clip(img[..., ::-1], 0, 1) * 255).astype(np.uint8)


def report_picture(scan: Scan, fit_vertices: np.ndarray, faces: np.ndarray, residual_mm: np.ndarray,
                   front: np.ndarray, title: str, *, max_mm: float = 20.0, size: int = 480,
                   renderer=None) -> np.ndarray:
    """``(H, W, 3)`` uint8 BGR report picture.

    Args:
        scan: the scan (registration frame). fit_vertices: ``(V, 3)`` the fit (same frame).
        faces: ``(F, 3)``. residual_mm: ``(V,)`` each fit vertex's distance to the scan, mm
            (NaN where the scan has no data, drawn grey).
        front: ``(3,)`` the fit's facing direction. title: the figures line.
    """
    from smplify.render.renderer import get_renderer

    r = renderer or get_renderer("software")  # as the photo outputs: no GL probe (1.5 s a process)
    sv, sf = scan_render_mesh(scan)
    W, H = int(size * 0.75), size
    pts = np.concatenate([scan.points, fit_vertices])
    panels = []
    for side in (0.0, 90.0):
        cam, R, eye = _camera_for(pts, front, side, W, H)
        panels.append(_panel(r, [(sv, sf, _SCAN), (fit_vertices, faces, _FIT)], cam, R, eye))
    cam, R, eye = _camera_for(pts, front, 0.0, W, H)
    res = np.asarray(residual_mm, np.float64)
    with warnings.catch_warnings():  # faces no scan point measured (a depth scan's back) stay NaN: grey
        warnings.simplefilter("ignore", RuntimeWarning)
        face_res = np.nanmean(np.where(np.isfinite(res), res, np.nan)[faces], 1) if np.isfinite(res).any() \
            else np.full(len(faces), np.nan)
    band = np.clip((np.nan_to_num(face_res, nan=-1) / max_mm * BANDS).astype(int), 0, BANDS - 1)
    cols = _band_colors(BANDS)
    meshes = [(fit_vertices, faces[(band == k) & np.isfinite(face_res)], cols[k]) for k in range(BANDS)]
    meshes.append((fit_vertices, faces[~np.isfinite(face_res)], (0.6, 0.6, 0.6)))
    heat = _panel(r, meshes, cam, R, eye)
    _colorbar(heat, cols, max_mm)
    img = np.concatenate(panels + [heat], 1)
    bar = np.full((34, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, title, (8, 23), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (30, 30, 30), 1, cv2.LINE_AA)
    labels = np.full((24, img.shape[1], 3), 255, np.uint8)
    for i, s in enumerate(("scan + fit, front", "scan + fit, side", "fit-to-scan distance")):
        cv2.putText(labels, s, (8 + i * W, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    return np.concatenate([bar, labels, img], 0)


def _colorbar(img: np.ndarray, cols, max_mm: float) -> None:
    H = img.shape[0]
    x0, y0, h = img.shape[1] - 34, 30, H - 80
    for k, c in enumerate(cols):
        y = y0 + int(h * (1 - (k + 1) / len(cols)))
        bgr = tuple(int(255 * v) for v in c[::-1])
        cv2.rectangle(img, (x0, y), (x0 + 12, y + h // len(cols)), bgr, -1)
    for v, y in ((0, y0 + h), (max_mm, y0)):
        cv2.putText(img, f"{v:g}", (x0 - 4, y + 14 if v == 0 else y - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    (40, 40, 40), 1, cv2.LINE_AA)
    cv2.putText(img, "mm", (x0 - 2, y0 + h + 28), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (40, 40, 40), 1, cv2.LINE_AA)
