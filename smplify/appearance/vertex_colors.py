"""Per-vertex colours from one image: sampled where the camera sees the vertex, filled elsewhere."""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.appearance.mesh_fill import harmonic_fill
from smplify.appearance.visibility import DepthPass, in_mask, point_visibility, project
from smplify.camera import Camera
from smplify.render.sampling import sample_image
from smplify.render.scene import vertex_normals

__all__ = ["VertexColors", "vertex_colors", "fill_vertex_colors"]


@dataclasses.dataclass(frozen=True, eq=False)
class VertexColors:
    """Colours of a body's vertices.

    Attributes:
        colors: ``(V, 3)`` uint8 RGB: the image's colour at seen vertices, the harmonic fill
            (:func:`~smplify.appearance.mesh_fill.harmonic_fill`) at the others.
        weight: ``(V,)`` float32, the cosine of the viewing angle where seen, 0 where filled.
    """

    colors: np.ndarray
    weight: np.ndarray


def fill_vertex_colors(faces: np.ndarray, samples: np.ndarray, weight: np.ndarray) -> VertexColors:
    """:class:`VertexColors` from ``(V, 3)`` RGB samples (0..255) valid where ``weight > 0``."""
    filled = harmonic_fill(faces, samples, weight > 0)
    return VertexColors(np.clip(filled + 0.5, 0, 255).astype(np.uint8), np.asarray(weight, np.float32))


def vertex_colors(vertices: np.ndarray, faces: np.ndarray, image_rgb: np.ndarray, camera: Camera,
                  person: int, dp: DepthPass, mask: np.ndarray | None = None,
                  normals: np.ndarray | None = None) -> VertexColors:
    """Colour the vertices of person ``person`` from the image.

    Args:
        vertices: ``(V, 3)`` camera-space vertices, metres.
        faces: ``(F, 3)`` the body model's (outward, counter-clockwise) faces.
        image_rgb: ``(H, W, 3)`` uint8 RGB image that ``camera`` belongs to.
        camera: the image's camera.
        person: index of this person in ``dp``.
        dp: the :class:`~smplify.appearance.visibility.DepthPass` of everybody in the image.
        mask: optional ``(H, W)`` bool person mask; vertices landing outside it count as unseen.
        normals: ``(V, 3)`` unit vertex normals, if already computed.
    """
    xy = project(vertices, camera)
    n = vertex_normals(vertices, faces) if normals is None else normals
    weight = point_visibility(vertices, n, xy, person, dp, skip_edges=mask is None)
    if mask is not None:
        weight = np.where(in_mask(xy, mask), weight, 0.0).astype(np.float32)
    samples = np.zeros((len(vertices), 3), np.float32)
    seen = weight > 0
    samples[seen] = sample_image(image_rgb, xy[seen])
    return fill_vertex_colors(faces, samples, weight)
