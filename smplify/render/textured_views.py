"""The textured pictures: the bodies coloured from the photo, over it and from the side.

Meshes coloured from the photo already hold its light, so they are drawn unlit over the photo
(where a good fit all but disappears into it; what sticks out is where the fit or the texture is
off) and nearly unlit from the side (:data:`SIDE_AMBIENT`: a little shading shows the shape).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from smplify.camera import Camera
from smplify.render.interface import Renderer
from smplify.render.scene import SceneMesh
from smplify.render.view_options import ViewOptions
from smplify.render.views import render_overlay, render_side

__all__ = ["textured_mesh", "render_textured_overlay", "render_textured_side", "SIDE_AMBIENT"]

SIDE_AMBIENT = 0.75


def textured_mesh(vertices: np.ndarray, split_vertex: np.ndarray, uv: np.ndarray, faces: np.ndarray,
                  texture_rgb: np.ndarray) -> SceneMesh:
    """A textured :class:`SceneMesh` of a body split along its texture seams.

    Args:
        vertices: ``(V, 3)`` the body's camera-space vertices.
        split_vertex: ``(T,)`` the body vertex of each split vertex.
        uv: ``(T, 2)`` glTF texture coordinates of the split vertices.
        faces: ``(F, 3)`` faces over the split vertices.
        texture_rgb: ``(S, S, 3)`` uint8 RGB.
    """
    return SceneMesh(np.asarray(vertices)[split_vertex], faces, uv=uv, texture=texture_rgb)


def render_textured_overlay(image_bgr: np.ndarray, meshes: Sequence[SceneMesh], camera: Camera,
                            options: ViewOptions | None = None, renderer: Renderer | None = None) -> np.ndarray:
    """:func:`~smplify.render.views.render_overlay` of textured (or vertex-coloured) meshes, unlit."""
    return render_overlay(image_bgr, meshes, camera, options, renderer, ambient=1.0)


def render_textured_side(meshes: Sequence[SceneMesh], camera: Camera, options: ViewOptions | None = None,
                         up: np.ndarray | None = None, renderer: Renderer | None = None) -> np.ndarray:
    """:func:`~smplify.render.views.render_side` of textured (or vertex-coloured) meshes."""
    return render_side(meshes, camera, options, up, renderer, ambient=SIDE_AMBIENT)
