"""Which surface points the camera sees: the depth buffer and labels of one render of everybody.

A point of person ``i`` is seen when it faces the camera, lies inside the picture, the label
buffer shows person ``i`` at its pixel and its depth is the buffer's there (within a tolerance
that grows with the pixel's footprint on a slanted surface), and the pixel is not within
:data:`EDGE_PX` of the outline of a person's silhouette: a fit never hugs the person exactly, so
the pixels along its outline are as often background as body (with a person mask, the mask
decides instead). Its weight is the cosine between
its normal and the line of sight, which later favours frontal views when frames are combined.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import cv2
import numpy as np
import torch

from smplify.camera import Camera, project_points
from smplify.render.interface import Renderer
from smplify.render.scene import RenderScene, SceneMesh

__all__ = ["DepthPass", "depth_pass", "point_visibility", "project", "in_mask", "MIN_COS", "DEPTH_TOL_M",
           "MAX_DEPTH_TOL_M", "EDGE_PX"]

#: Surfaces seen more obliquely than this cosine (about 81 degrees) count as unseen.
MIN_COS = 0.15
#: Pixels (of the image) along silhouette outlines that are not sampled.
EDGE_PX = 2
#: Depth tolerance: this much, plus 1.5 pixel footprints along the slant, at most MAX_DEPTH_TOL_M.
DEPTH_TOL_M = 0.01
MAX_DEPTH_TOL_M = 0.04


@dataclasses.dataclass(frozen=True, eq=False)
class DepthPass:
    """The depth and label buffers of all people seen by ``camera``.

    Attributes:
        depth: ``(h, w)`` float32 camera-space z, metres (0 = background).
        labels: ``(h, w)`` int16 index of the person in front (-1 = background).
        camera: the camera (and picture size) they were rendered with: the image's camera
            scaled by ``scale``.
        scale: buffer pixels per image pixel (at most 1: large photos get a smaller depth pass).
        inner: ``(h, w)`` bool, pixels at least :data:`EDGE_PX` from any silhouette outline.
    """

    depth: np.ndarray
    labels: np.ndarray
    camera: Camera
    scale: float = 1.0
    inner: np.ndarray | None = None


def depth_pass(vertices: Sequence[np.ndarray], faces: np.ndarray, camera: Camera, renderer: Renderer,
               max_side: int = 2048) -> DepthPass:
    """Render everybody once with labels.

    Args:
        vertices: per person ``(V, 3)`` camera-space vertices, metres (OpenCV axes).
        faces: ``(F, 3)`` the body model's faces.
        camera: the image's camera.
        renderer: any :class:`~smplify.render.interface.Renderer`.
        max_side: the buffers' longer side at most (the camera is scaled down to fit).
    """
    s = min(1.0, max_side / max(camera.width, camera.height))
    cam = camera.scaled(s) if s < 1.0 else camera
    # One person: the mask is the label buffer, and the renderer's label pass is not needed.
    one = len(vertices) == 1
    out = renderer.render(RenderScene(tuple(SceneMesh(v, faces) for v in vertices), cam), labels=not one)
    labels = np.where(out.mask, 0, -1).astype(np.int16) if one else out.labels
    inner = None
    if EDGE_PX > 0:
        kernel = np.ones((2 * max(1, round(EDGE_PX * s)) + 1,) * 2, np.uint8)
        inner = cv2.erode(labels, kernel) == cv2.dilate(labels, kernel)
    return DepthPass(out.depth, labels, cam, s, inner)


def project(points: np.ndarray, camera: Camera) -> np.ndarray:
    """``(P, 3)`` camera-space points -> ``(P, 2)`` float32 pixel coordinates of ``camera``."""
    return project_points(torch.from_numpy(np.ascontiguousarray(points, np.float32)), camera.K_tensor()).numpy()


def in_mask(xy: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``(P,)`` bool: the pixels ``xy`` ``(P, 2)`` lie inside the ``(H, W)`` bool ``mask``."""
    h, w = mask.shape
    col = np.floor(xy[:, 0]).astype(np.int64)
    row = np.floor(xy[:, 1]).astype(np.int64)
    ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    out = np.zeros(len(xy), bool)
    out[ok] = mask[row[ok], col[ok]]
    return out


def point_visibility(points: np.ndarray, normals: np.ndarray, xy: np.ndarray, person: int,
                     dp: DepthPass, *, skip_edges: bool = True) -> np.ndarray:
    """How well the camera sees each point.

    Args:
        points: ``(P, 3)`` camera-space surface points of person ``person``, metres.
        normals: ``(P, 3)`` their outward unit normals.
        xy: ``(P, 2)`` their image pixels (:func:`project` with the image's camera).
        person: the points' person, an index into the meshes of ``dp``.
        dp: the :class:`DepthPass` of everybody.
        skip_edges: leave out the pixels along silhouette outlines (``dp.inner``); a person
            mask, where there is one, does that job better.
    Returns:
        ``(P,)`` float32: the cosine of the viewing angle where seen, 0 where not.
    """
    cam = dp.camera
    p = np.asarray(points, np.float32)
    cos = -np.einsum("pc,pc->p", np.asarray(normals, np.float32), p)
    cos /= np.maximum(np.sqrt(np.einsum("pc,pc->p", p, p)), 1e-9)
    col = np.floor(xy[:, 0] * dp.scale).astype(np.int64)
    row = np.floor(xy[:, 1] * dp.scale).astype(np.int64)
    ok = (cos > MIN_COS) & (p[:, 2] > 0) & (col >= 0) & (col < cam.width) & (row >= 0) & (row < cam.height)
    idx = np.flatnonzero(ok)
    r, c, z = row[idx], col[idx], p[idx, 2]
    tol = np.minimum(DEPTH_TOL_M + 1.5 * (z / cam.fx) / cos[idx], MAX_DEPTH_TOL_M)
    seen = (dp.labels[r, c] == person) & (np.abs(dp.depth[r, c] - z) <= tol)
    if skip_edges and dp.inner is not None:
        seen &= dp.inner[r, c]
    weight = np.zeros(len(p), np.float32)
    weight[idx[seen]] = cos[idx[seen]]
    return weight
