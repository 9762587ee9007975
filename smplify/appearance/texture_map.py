"""A UV texture map of one image: every texel the camera sees takes the image's colour there.

Texels take the position and normal of their surface point (barycentric in the face their centre
lies in, see :mod:`smplify.appearance.texel_map`). Seen texels are sampled bilinearly from the
image; the others take the filled vertex colours interpolated over their face, so the unseen
side carries the colours of the nearest seen surface instead of a hole; the gutter round each
island copies its edge.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.appearance.texel_map import TexelMap, texel_map
from smplify.appearance.uv_layout import UVLayout
from smplify.appearance.visibility import DepthPass, in_mask, point_visibility, project
from smplify.camera import Camera
from smplify.render.sampling import sample_image

__all__ = ["TextureMap", "extract_texture", "texels_on_surface", "facing_texels", "assemble_texture"]


@dataclasses.dataclass(frozen=True, eq=False)
class TextureMap:
    """A texture for a :class:`~smplify.appearance.uv_layout.UVLayout`.

    Attributes:
        image: ``(S, S, 3)`` uint8 RGB, row 0 at ``v = 0`` (glTF's top).
        weight: ``(S, S)`` float32, the viewing cosine of seen texels, 0 for filled ones.
        layout: the layout the texels follow.
    """

    image: np.ndarray
    weight: np.ndarray
    layout: UVLayout


def texels_on_surface(vertices: np.ndarray, normals: np.ndarray, tm: TexelMap,
                      rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 3)`` positions and ``(N, 3)`` unit normals of the covered texels' surface points
    (of the texels ``rows`` only, when given)."""
    w = tm.interp if rows is None else tm.interp[rows]
    pts = w @ np.asarray(vertices, np.float32)
    nrm = w @ np.asarray(normals, np.float32)
    nrm /= np.maximum(np.sqrt(np.einsum("pc,pc->p", nrm, nrm)), 1e-12)[:, None]
    return pts, nrm


def facing_texels(vertices: np.ndarray, normals: np.ndarray, layout: UVLayout, tm: TexelMap) -> np.ndarray:
    """Indices of the texels whose face has a corner facing the camera (the others cannot be seen)."""
    v = np.asarray(vertices, np.float32)
    facing = np.einsum("vc,vc->v", np.asarray(normals, np.float32), v) < 0
    return np.flatnonzero(facing[layout.faces].any(1)[tm.face])


def assemble_texture(layout: UVLayout, tm: TexelMap, samples: np.ndarray, weight: np.ndarray,
                     vertex_rgb: np.ndarray) -> TextureMap:
    """The texture from per-texel ``samples`` ``(N, 3)`` (0..255) valid where ``weight`` ``(N,)`` > 0,
    the others filled from ``vertex_rgb`` ``(V, 3)``."""
    s = tm.size
    col = tm.interp @ np.asarray(vertex_rgb, np.float32)
    seen = weight > 0
    col[seen] = samples[seen]
    img = np.zeros((s * s, 3), np.uint8)
    img[tm.flat] = np.clip(col + 0.5, 0, 255).astype(np.uint8)
    w = np.zeros(s * s, np.float32)
    w[tm.flat] = weight
    return TextureMap(tm.fill_gutter(img.reshape(s, s, 3)), w.reshape(s, s), layout)


def extract_texture(vertices: np.ndarray, normals: np.ndarray, layout: UVLayout, size: int,
                    image_rgb: np.ndarray, camera: Camera, person: int, dp: DepthPass,
                    vertex_rgb: np.ndarray, mask: np.ndarray | None = None) -> TextureMap:
    """The texture of person ``person`` from one image.

    Args:
        vertices, normals: ``(V, 3)`` camera-space vertices (metres) and their unit normals.
        layout: the body model's :class:`UVLayout`.
        size: texture side in texels.
        image_rgb: ``(H, W, 3)`` uint8 RGB image of ``camera``.
        person: index of this person in ``dp``.
        dp: the depth pass of everybody in the image.
        vertex_rgb: ``(V, 3)`` filled vertex colours for the texels nobody sees.
        mask: optional ``(H, W)`` bool person mask; texels landing outside it count as unseen.
    """
    tm = texel_map(layout, size)
    rows = facing_texels(vertices, normals, layout, tm)
    pts, nrm = texels_on_surface(vertices, normals, tm, rows)
    xy = project(pts, camera)
    w = point_visibility(pts, nrm, xy, person, dp, skip_edges=mask is None)
    if mask is not None:
        w = np.where(in_mask(xy, mask), w, 0.0).astype(np.float32)
    seen = np.flatnonzero(w > 0)
    samples = np.zeros((len(tm.face), 3), np.float32)
    samples[rows[seen]] = sample_image(image_rgb, xy[seen])
    weight = np.zeros(len(tm.face), np.float32)
    weight[rows[seen]] = w[seen]
    return assemble_texture(layout, tm, samples, weight, vertex_rgb)
