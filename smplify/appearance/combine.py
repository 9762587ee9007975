"""Appearance from several frames: each surface point takes the frames that see it best.

Per vertex and per texel, the frames' colours are averaged with weights ``cos ** VIEW_POWER``
(``cos``: the viewing angle's cosine where the frame sees the point, 0 where not), so a point
seen head-on in one frame and at a grazing angle in another takes the head-on colour. Points no
frame sees are filled as for one image. :func:`video_appearance` is the whole chain for one
person of a video: pass it the person's per-frame fits and frames.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from smplify.appearance.extract import PersonAppearance, extract_appearance
from smplify.appearance.options import AppearanceOptions
from smplify.appearance.texel_map import texel_map
from smplify.appearance.texture_map import TextureMap, assemble_texture
from smplify.appearance.vertex_colors import VertexColors, fill_vertex_colors
from smplify.camera import Camera
from smplify.errors import ShapeError

__all__ = ["combine_appearances", "video_appearance", "VIEW_POWER"]

#: Sharpness of the preference for frontal views (4: a point seen at 25 degrees outweighs one
#: seen at 60 degrees 10 to 1).
VIEW_POWER = 4.0


def _blend(colors: Sequence[np.ndarray], weights: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean ``(N, 3)`` of per-frame colours ``(N, 3)`` and the best weight ``(N,)``."""
    acc = np.zeros(colors[0].shape, np.float64)
    tot = np.zeros(len(colors[0]), np.float64)
    for c, w in zip(colors, weights):
        k = np.asarray(w, np.float64) ** VIEW_POWER
        acc += k[:, None] * c
        tot += k
    mean = acc / np.maximum(tot, 1e-30)[:, None]
    return mean, np.max(np.stack(weights), axis=0).astype(np.float32)


def combine_appearances(parts: Sequence[PersonAppearance], faces: np.ndarray) -> PersonAppearance:
    """One person's appearance from several frames' (same body model, same texture layout and size).

    Args:
        parts: the person's :class:`PersonAppearance` per frame.
        faces: ``(F, 3)`` the body model's faces.
    """
    if not parts:
        raise ShapeError("combine_appearances needs at least one frame's appearance")
    cols, w = _blend([p.vertex.colors.astype(np.float64) for p in parts], [p.vertex.weight for p in parts])
    vc: VertexColors = fill_vertex_colors(faces, cols, w)
    texs = [p.texture for p in parts]
    if any(t is None for t in texs):
        return PersonAppearance(vc, None)
    layout = texs[0].layout
    if any(t.layout.key != layout.key or t.image.shape != texs[0].image.shape for t in texs):
        raise ShapeError("the frames' textures differ in layout or size; make them with the same options")
    tm = texel_map(layout, texs[0].image.shape[0])
    flat = tm.flat
    tc, tw = _blend([t.image.reshape(-1, 3)[flat].astype(np.float64) for t in texs],
                    [t.weight.reshape(-1)[flat] for t in texs])
    tex: TextureMap = assemble_texture(layout, tm, tc.astype(np.float32), tw, vc.colors)
    return PersonAppearance(vc, tex)


def video_appearance(frames: Sequence[tuple[np.ndarray, Sequence[np.ndarray], int, Camera]], faces: np.ndarray, *,
                     body=None, options: AppearanceOptions | None = None, renderer=None,
                     masks: Sequence[np.ndarray | None] | None = None) -> PersonAppearance:
    """One person's colours from the frames of a video.

    Args:
        frames: per frame ``(image_bgr, vertices, person, camera)``: the ``(H, W, 3)`` uint8 BGR
            frame, every fitted person's ``(V, 3)`` camera-space vertices in it (so others hide
            this person where they stand in front), this person's index among them, and the
            frame's camera. Frames where the person is not fitted are simply left out.
        faces: ``(F, 3)`` the body model's faces.
        body: the body model (for its texture layout).
        options: as for :func:`~smplify.appearance.extract.extract_appearance`.
        renderer: for the depth passes.
        masks: per frame an optional ``(H, W)`` bool mask of the person.
    """
    parts = []
    for k, (img, verts, person, cam) in enumerate(frames):
        m = None if masks is None else [None] * len(verts)
        if m is not None:
            m[person] = masks[k]
        parts.append(extract_appearance(img, verts, faces, cam, body=body, options=options, renderer=renderer,
                                        masks=m, people=[person])[0])
    return combine_appearances(parts, faces)
