"""The pictures: overlay, side view, keypoints view and the report sheet that holds all three.

All functions take and return OpenCV BGR ``uint8`` images. Meshes are
:class:`~smplify.render.scene.SceneMesh` in the image camera's OpenCV coordinates. Per-frame use
(videos): build the renderer once (``get_renderer``) and pass it to :func:`render_overlay`.
``options`` is a :class:`~smplify.render.view_options.ViewOptions` or any object with its
attributes (e.g. :class:`smplify.io.options.OutputOptions`).
"""

from __future__ import annotations

import math
from typing import Sequence

import cv2
import numpy as np

from smplify.camera import Camera
from smplify.errors import ShapeError
from smplify.keypoints import get_layout
from smplify.render.colors import person_color, to_bgr255
from smplify.render.interface import Renderer, RenderOutput
from smplify.render.renderer import get_renderer
from smplify.render.scene import RenderScene, SceneMesh, side_view_scene, side_view_transform
from smplify.render.view_options import ViewOptions

__all__ = ["render_overlay", "render_result_overlay", "render_side", "draw_keypoints", "make_report", "person_meshes",
           "body_up_vectors", "composite", "report_caption", "SIDE_BACKGROUND"]

SIDE_BACKGROUND = (236, 236, 236)  # BGR
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def person_meshes(people, vertices: Sequence[np.ndarray], faces: np.ndarray,
                  options: ViewOptions | None = None, indices: Sequence[int] | None = None) -> list[SceneMesh]:
    """Scene meshes for fitted people, coloured by track id (videos) or position in the result.

    Args:
        people: fitted :class:`~smplify.fitting.result.PersonFit` (``ok`` ones), aligned with
            ``vertices``.
        vertices: per person ``(V, 3)`` camera-space vertices, metres.
        faces: ``(F, 3)`` the body model's faces.
        options: for ``colors``.
        indices: each person's index in ``result.people`` (default ``0, 1, ...``), which picks the
            colour when there is no track id, so meshes and keypoints views agree.
    """
    opts = ViewOptions.of(options)
    idx = list(indices) if indices is not None else list(range(len(vertices)))
    out = []
    for i, p, v in zip(idx, people, vertices):
        key = p.track_id if getattr(p, "track_id", None) is not None else i
        out.append(SceneMesh(v, faces, person_color(key, opts.colors)))
    return out


def body_up_vectors(people) -> list[np.ndarray]:
    """Each fitted person's up direction (model-frame ``+y`` rotated by ``global_orient``), camera frame."""
    import roma  # the fit's rotation library, already loaded (kornia's import costs ~0.3 s more)
    import torch

    aa = [np.asarray(p.global_orient, np.float32) for p in people
          if getattr(p, "ok", False) and p.global_orient is not None]
    if not aa:
        return []
    R = roma.rotvec_to_rotmat(torch.as_tensor(np.stack(aa))).numpy()
    return [r[:, 1].astype(np.float64) for r in R]


def _picture_camera(camera: Camera, opts: ViewOptions) -> Camera:
    s = opts.picture_scale(camera.width, camera.height)
    return camera.scaled(s) if s != 1.0 else camera


def _fit_image(image_bgr: np.ndarray, camera: Camera) -> np.ndarray:
    if image_bgr.ndim == 2:
        image_bgr = cv2.cvtColor(image_bgr, cv2.COLOR_GRAY2BGR)
    if image_bgr.ndim != 3 or image_bgr.shape[2] not in (3, 4):
        raise ShapeError(f"image has shape {image_bgr.shape}, expected (H, W, 3) BGR")
    image_bgr = image_bgr[..., :3]
    if image_bgr.shape[:2] != (camera.height, camera.width):
        image_bgr = cv2.resize(image_bgr, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(image_bgr)


def _scene(meshes: Sequence[SceneMesh], cam: Camera, ambient: float | None) -> RenderScene:
    return RenderScene(tuple(meshes), cam) if ambient is None else RenderScene(tuple(meshes), cam, ambient=ambient)


def composite(image_bgr: np.ndarray, out: RenderOutput, alpha: float) -> np.ndarray:
    """``image * (1 - alpha * coverage) + alpha * color``: the rendered meshes over the image."""
    res = image_bgr.copy()
    rows = np.flatnonzero(out.coverage.any(axis=1))
    if len(rows) == 0:
        return res
    cols = np.flatnonzero(out.coverage[rows[0]:rows[-1] + 1].any(axis=0))
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))  # only where meshes are
    a = (float(alpha) * out.coverage[box])[..., None]
    mix = image_bgr[box].astype(np.float32) * (1.0 - a) + float(alpha) * 255.0 * out.color[box][..., ::-1]
    res[box] = np.clip(mix + 0.5, 0, 255).astype(np.uint8)
    return res


def render_overlay(image_bgr: np.ndarray, meshes: Sequence[SceneMesh], camera: Camera,
                   options: ViewOptions | None = None, renderer: Renderer | None = None,
                   ambient: float | None = None) -> np.ndarray:
    """Meshes drawn semi-transparently over the image, one depth buffer for all of them.

    Args:
        image_bgr: ``(H, W, 3)`` uint8 BGR, the image ``camera`` belongs to (resized if needed).
        meshes: the people's meshes (camera coordinates of ``camera``).
        camera: the image's intrinsics.
        options: ``alpha`` (opacity), ``scale`` and ``max_side`` (output resolution), ``renderer``.
        renderer: a renderer to reuse (default: ``get_renderer(options.renderer)``).
        ambient: the scene's ambient light (default :class:`RenderScene`'s; 1 = unlit, for
            meshes coloured from the photo, which already holds its light).
    Returns:
        ``(round(H * s), round(W * s), 3)`` uint8 BGR, ``s = options.picture_scale(W, H)``.
    """
    opts = ViewOptions.of(options)
    cam = _picture_camera(camera, opts)
    img = _fit_image(image_bgr, cam)
    if not meshes:
        return img.copy()
    r = renderer or get_renderer(opts.renderer)
    return composite(img, r.render(_scene(meshes, cam, ambient)), opts.alpha)


def render_result_overlay(image_bgr: np.ndarray, result, vertices: Sequence[np.ndarray], faces: np.ndarray,
                          options: ViewOptions | None = None, renderer: Renderer | None = None) -> np.ndarray:
    """:func:`render_overlay` of a :class:`~smplify.fitting.result.FitResult` (one video frame).

    Args:
        image_bgr: the frame, ``(H, W, 3)`` uint8 BGR.
        result: the frame's fit; people keep their colour across frames through ``track_id``.
        vertices: per fitted person (``ok``, in order) ``(V, 3)`` camera-space vertices
            (:func:`smplify.io.result_vertices`).
        faces: ``(F, 3)`` the body model's faces.
        options: alpha, colours, scale, renderer.
        renderer: build it once per video (``get_renderer(options.renderer)``) and pass it here.
    """
    idx = [i for i, p in enumerate(result.people) if p.ok]
    meshes = person_meshes([result.people[i] for i in idx], vertices, faces, options, indices=idx)
    return render_overlay(image_bgr, meshes, result.camera, options, renderer)


def _text(img, s, org, scale, color=(255, 255, 255), thick=1, outline=True):
    """Text at ``org`` (baseline left); ``outline`` puts it on a dark box so it reads on photos."""
    if outline:
        (w, h), base = cv2.getTextSize(s, _FONT, scale, thick)
        pad = max(2, int(round(h * 0.3)))
        x, y = org
        cv2.rectangle(img, (x - pad, y - h - pad), (x + w + pad, y + base + pad // 2), (25, 25, 25), -1)
    cv2.putText(img, s, org, _FONT, scale, color, thick, cv2.LINE_AA)


def _ui(img) -> tuple[float, int]:
    """Font scale and thickness for an image of this size."""
    s = max(img.shape[:2]) / 1400.0
    return max(0.4, 0.7 * s), max(1, int(round(1.5 * s)))


def render_side(meshes: Sequence[SceneMesh], camera: Camera, options: ViewOptions | None = None,
                up: np.ndarray | None = None, renderer: Renderer | None = None,
                ambient: float | None = None) -> np.ndarray:
    """The bodies seen from the side: the camera turned 90 degrees about the group's vertical axis.

    The original camera is off the left edge, looking right; ticks along the bottom mark the
    distance from it (metres), so a body placed too far or too near shows at once.

    Args:
        meshes: the people's meshes in ``camera``'s coordinates.
        camera: the image's intrinsics (the side picture has the same size and focal length).
        options: ``scale``, ``max_side``, ``renderer``.
        up: ``(3,)`` the group's up direction in camera coordinates (default ``-y``; see
            :func:`smplify.render.scene.group_up`).
        ambient: as for :func:`render_overlay`.
    Returns:
        ``(H * s, W * s, 3)`` uint8 BGR on a light grey background (``s`` as in :func:`render_overlay`).
    """
    opts = ViewOptions.of(options)
    cam = _picture_camera(camera, opts)
    bg = np.empty((cam.height, cam.width, 3), np.uint8)
    bg[:] = SIDE_BACKGROUND
    fs, th = _ui(bg)
    if not meshes:
        _text(bg, "side view: nobody fitted", (10, int(30 * fs / 0.7)), fs, (60, 60, 60), th, outline=False)
        return bg
    scene = _scene(meshes, cam, ambient)
    side = side_view_scene(scene, up)
    r = renderer or get_renderer(opts.renderer)
    out = composite(bg, r.render(side), 1.0)
    _depth_ticks(out, scene, side, up, fs, th)
    _text(out, "side view: camera on the left, looking right", (10, int(30 * fs / 0.7)), fs,
          (60, 60, 60), th, outline=False)
    return out


def _depth_ticks(img, scene: RenderScene, side: RenderScene, up, fs, th) -> None:
    """Ticks at whole metres of distance from the original camera, along the bottom edge."""
    cam = side.camera
    A, c, d = side_view_transform(scene, up)
    dist_c = float(c @ A[0])  # distance of the group's centre along the horizontal view direction
    H, W = img.shape[:2]
    col = (90, 90, 90)
    s_lo = dist_c + (0 - cam.cx) * d / cam.fx
    s_hi = dist_c + (W - cam.cx) * d / cam.fx
    step = 1 if s_hi - s_lo < 12 else 5
    for m in range(max(0, int(math.floor(s_lo))), int(math.ceil(s_hi)) + 1):
        if m % step:
            continue
        x = int(round(cam.cx + cam.fx * (m - dist_c) / d))
        if 0 <= x < W:
            cv2.line(img, (x, H - 1), (x, H - 1 - int(12 * fs / 0.7)), col, th, cv2.LINE_AA)
            _text(img, f"{m} m", (x + 3, H - 1 - int(16 * fs / 0.7)), fs * 0.8, col, th, outline=False)


def draw_keypoints(image_bgr: np.ndarray, people, camera: Camera, options: ViewOptions | None = None,
                   min_side: int = 1000) -> np.ndarray:
    """Detected keypoints (white) against the fit's reprojected ones (person colour), joined by lines.

    The picture has the image's size times ``options.picture_scale``, enlarged so that its longer side
    is at least ``min_side`` pixels (small photos would leave no room for the points).

    Args:
        image_bgr: the image (shown dimmed).
        people: all :class:`~smplify.fitting.result.PersonFit` of the result (unfitted people
            show their detections only).
        camera: the image's intrinsics (pixels are scaled with ``options.picture_scale``).
        options: ``scale``, ``colors``.
    """
    opts = ViewOptions.of(options)
    s = opts.picture_scale(camera.width, camera.height)
    if max(camera.width, camera.height) * s < min_side:  # points and lines need pixels
        s = min_side / max(camera.width, camera.height)
    cam = camera.scaled(s) if s != 1.0 else camera
    img = (_fit_image(image_bgr, cam).astype(np.float32) * 0.55).astype(np.uint8)
    sx, sy = cam.width / camera.width, cam.height / camera.height
    fs, th = _ui(img)
    rad = max(2, int(round(5 * fs / 0.7)))
    for i, p in enumerate(people):
        kp = p.keypoints2d
        key = p.track_id if p.track_id is not None else i
        colr = to_bgr255(person_color(key, opts.colors))
        det = kp.xy * np.array([sx, sy], np.float32)
        vis = kp.conf > 0
        lay = get_layout(kp.layout)
        for a, b in lay.edge_indices():
            if vis[a] and vis[b]:
                cv2.line(img, _pt(det[a]), _pt(det[b]), (200, 200, 200), th, cv2.LINE_AA)
        fit = None
        if p.ok and p.keypoints2d_fit is not None:
            fit = np.asarray(p.keypoints2d_fit, np.float32) * np.array([sx, sy], np.float32)
            valid = np.asarray(p.keypoints3d_valid, bool) & vis & np.isfinite(fit).all(1)
            for j in np.nonzero(valid)[0]:
                cv2.line(img, _pt(det[j]), _pt(fit[j]), colr, th, cv2.LINE_AA)
        for j in np.nonzero(vis)[0]:
            cv2.circle(img, _pt(det[j]), rad, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.circle(img, _pt(det[j]), rad, (0, 0, 0), 1, cv2.LINE_AA)
        if fit is not None:
            for j in np.nonzero(valid)[0]:
                cv2.circle(img, _pt(fit[j]), rad, colr, -1, cv2.LINE_AA)
                cv2.circle(img, _pt(fit[j]), rad, (0, 0, 0), 1, cv2.LINE_AA)
        if kp.bbox is not None and not p.ok:
            x0, y0, x1, y1 = (kp.bbox * np.array([sx, sy, sx, sy])).astype(int)
            cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 255), th)
            _text(img, "not fitted", (x0 + 4, y0 + int(24 * fs / 0.7)), fs, (80, 80, 255), th)
    _text(img, "white: detected keypoints   colour: fitted model, reprojected", (10, int(30 * fs / 0.7)), fs,
          (255, 255, 255), th)
    return img


def _pt(xy) -> tuple[int, int]:
    return (int(round(float(xy[0]))), int(round(float(xy[1]))))


def make_report(panels: Sequence[np.ndarray], caption: str, max_height: int = 720) -> np.ndarray:
    """Panels side by side at one height (at most ``max_height``), under a one-line caption.

    Args:
        panels: BGR images (e.g. overlay, side, keypoints).
        caption: text for the top strip (image name, people, reprojection error).
    """
    if not panels:
        raise ShapeError("make_report needs at least one panel")
    h = min(max_height, max(p.shape[0] for p in panels))
    scaled = [cv2.resize(p, (max(1, int(round(p.shape[1] * h / p.shape[0]))), h), interpolation=cv2.INTER_AREA)
              if p.shape[0] != h else p for p in panels]
    gap = 6
    width = sum(p.shape[1] for p in scaled) + gap * (len(scaled) - 1)
    bar = max(32, int(round(h * 0.06)))
    sheet = np.full((h + bar, width, 3), 30, np.uint8)
    x = 0
    for p in scaled:
        sheet[bar:, x:x + p.shape[1]] = p
        x += p.shape[1] + gap
    fs = bar / 48.0
    while fs > 0.3 and cv2.getTextSize(caption, _FONT, fs, 1)[0][0] > width - 20:
        fs *= 0.9
    _text(sheet, caption, (10, int(bar * 0.7)), fs, (255, 255, 255), max(1, int(round(fs * 1.6))), outline=False)
    return sheet


def report_caption(name: str | None, people, frame_index: int | None = None) -> str:
    """``"skier.jpg - 1 of 1 people fitted - reprojection error (median): 4.2 px"``."""
    ok = [p for p in people if p.ok]
    errs = [p.quality.reproj_median_px for p in ok if math.isfinite(p.quality.reproj_median_px)]
    parts = [name or "image"]
    if frame_index is not None:
        parts[0] += f" frame {frame_index}"
    parts.append(f"{len(ok)} of {len(people)} people fitted")
    if errs:
        parts.append("reprojection error (median): " + ", ".join(f"{e:.1f} px" for e in errs))
    return "  -  ".join(parts)

