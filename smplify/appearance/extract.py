"""`extract_appearance`: vertex colours and texture maps of every fitted person in one image.

One depth pass renders everybody (so people occlude each other), then each person's vertices
and texels are sampled where seen and filled where not. The fit itself is never changed.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import cv2
import numpy as np

from smplify.appearance.body_uv import body_uv_layout
from smplify.appearance.options import AppearanceOptions
from smplify.appearance.texture_map import TextureMap, extract_texture
from smplify.appearance.uv_layout import UVLayout
from smplify.appearance.vertex_colors import VertexColors, vertex_colors
from smplify.appearance.visibility import depth_pass
from smplify.camera import Camera
from smplify.errors import ShapeError
from smplify.render.interface import Renderer
from smplify.render.renderer import get_renderer
from smplify.render.scene import vertex_normals

__all__ = ["PersonAppearance", "extract_appearance"]


@dataclasses.dataclass(frozen=True, eq=False)
class PersonAppearance:
    """One person's colours from one image (or several, see :mod:`smplify.appearance.combine`).

    Attributes:
        vertex: per-vertex colours (always made: textures fill unseen texels from them).
        texture: the UV texture map, or ``None`` when not asked for.
    """

    vertex: VertexColors
    texture: TextureMap | None = None


def _image_rgb(image_bgr: np.ndarray, camera: Camera) -> np.ndarray:
    img = np.asarray(image_bgr)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        raise ShapeError(f"image is {img.dtype} {img.shape}, expected (H, W, 3) uint8 BGR")
    if img.shape[:2] != (camera.height, camera.width):
        raise ShapeError(f"image is {img.shape[1]}x{img.shape[0]} but its camera is "
                         f"{camera.width}x{camera.height}")
    return cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2RGB)


def extract_appearance(image_bgr: np.ndarray, vertices: Sequence[np.ndarray], faces: np.ndarray,
                       camera: Camera, *, body=None, layout: UVLayout | None = None,
                       options: AppearanceOptions | None = None, masks: Sequence[np.ndarray | None] | None = None,
                       renderer: Renderer | None = None, people: Sequence[int] | None = None
                       ) -> list[PersonAppearance]:
    """Colours of every fitted person in one image.

    Args:
        image_bgr: ``(H, W, 3)`` uint8 BGR image the fit was made on.
        vertices: per fitted person ``(V, 3)`` camera-space vertices, metres (OpenCV axes).
        faces: ``(F, 3)`` the body model's faces.
        camera: the image's camera (``H x W``).
        body: the body model (for its texture layout when ``layout`` is not given).
        layout: the texture layout (default: :func:`~smplify.appearance.body_uv.body_uv_layout`).
        options: ``texture`` (make textures), ``texture_size``, ``depth_max_side``.
        masks: per person an optional ``(H, W)`` bool mask; pixels outside it are not sampled.
        renderer: for the depth pass (default: ``get_renderer("auto")``).
        people: which of the people to colour (default: all); the others still hide them.
    Returns:
        One :class:`PersonAppearance` per coloured person, in order.

    Raises:
        ShapeError: an image that does not match its camera, or a mask that does not match the image.
        ModelFileError: a texture asked for a body model without texture coordinates.
    """
    opts = options or AppearanceOptions(texture=True, vertex_colors=True)
    rgb = _image_rgb(image_bgr, camera)
    f = np.asarray(faces, np.int64)
    if opts.texture and layout is None:
        layout = body_uv_layout(body)
    dp = depth_pass(vertices, f, camera, renderer or get_renderer("auto"), opts.depth_max_side)
    out = []
    for i in range(len(vertices)) if people is None else people:
        v = vertices[i]
        m = None if masks is None else masks[i]
        if m is not None and np.shape(m) != (camera.height, camera.width):
            raise ShapeError(f"mask of person {i} is {np.shape(m)}, expected ({camera.height}, {camera.width})")
        n = vertex_normals(v, f)
        vc = vertex_colors(v, f, rgb, camera, i, dp, m, normals=n)
        tex = None
        if opts.texture:
            tex = extract_texture(v, n, layout, opts.texture_size, rgb, camera, i, dp, vc.colors, m)
        out.append(PersonAppearance(vc, tex))
    return out
