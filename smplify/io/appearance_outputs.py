"""`write_appearance_outputs`: the appearance files and pictures of one fitted image.

Per fitted person ``i`` (its index in ``result.people``):

- texture: ``person_<i>_textured.glb`` (glTF, +Y up, embedded PNG) and ``person_<i>_textured.obj``
  with ``.mtl`` and ``.png`` (axes as the other mesh files, see ``world``);
- vertex colours: ``person_<i>_colors.ply``;
- with the texture and the overlay / side views asked for: ``overlay_textured.png`` and
  ``side_textured.png`` (everybody in one picture, as ``overlay.png`` and ``side.png``).

Nothing here changes the fit. Colours come from :func:`smplify.appearance.extract_appearance`;
a person who carries a mask (``--mask``) is sampled only inside it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from smplify.appearance.body_uv import body_uv_layout
from smplify.appearance.extract import PersonAppearance, extract_appearance
from smplify.appearance.options import AppearanceOptions
from smplify.io.atomic import atomic_write_bytes
from smplify.io.colored_ply import write_colored_ply
from smplify.io.textured_glb import write_textured_glb
from smplify.io.textured_obj import png_bytes, write_textured_obj

__all__ = ["write_appearance_outputs", "write_person_appearance"]


def write_person_appearance(out_dir: str | os.PathLike, index: int, vertices: np.ndarray, faces: np.ndarray,
                            app: PersonAppearance, split=None, *, colors: bool = True,
                            world: bool = False) -> dict[str, Path]:
    """Write one person's appearance files (see the module docstring): the textured meshes when
    ``app`` has a texture (``split``: the layout's :class:`~smplify.appearance.uv_layout.SeamSplit`),
    the coloured PLY when ``colors``."""
    out: dict[str, Path] = {}
    d = Path(out_dir)
    if app.texture is not None:
        v = np.asarray(vertices)[split.vertex]
        name, png = f"person_{index}_textured", png_bytes(app.texture.image)
        out[f"{name}.glb"] = write_textured_glb(d / f"{name}.glb", v, split.faces, split.uv, png)
        out.update(write_textured_obj(d / f"{name}.obj", v, split.faces, split.uv, png, world=world))
    if colors:
        out[f"person_{index}_colors.ply"] = write_colored_ply(d / f"person_{index}_colors.ply", vertices, faces,
                                                              app.vertex.colors, world=world)
    return out


def _mask(person, camera) -> np.ndarray | None:
    """The person's mask (``--mask``: the user's or the detector's) as an image-sized bool map, if any."""
    m = getattr(person.keypoints2d, "mask", None)
    if m is None or tuple(m.image_size) != (camera.height, camera.width):
        return None
    return m.binary()


def write_appearance_outputs(result, image_bgr: np.ndarray, vertices: Sequence[np.ndarray], faces: np.ndarray,
                             out_dir: str | os.PathLike, *, body, appearance: AppearanceOptions, options=None,
                             renderer=None) -> dict[str, Path]:
    """Colour the fitted people of ``result`` from ``image_bgr`` and write their files.

    Args:
        result: the :class:`~smplify.fitting.result.FitResult` (its ``ok`` people, in order,
            are ``vertices``).
        image_bgr: ``(H, W, 3)`` uint8 BGR, the fitted image (its camera: ``result.camera``).
        vertices: per fitted person ``(V, 3)`` camera-space vertices.
        faces: ``(F, 3)`` the body model's faces.
        out_dir: existing folder.
        body: the body model (its texture layout).
        appearance: what to make; nothing is written unless ``texture`` or ``vertex_colors``.
        options: :class:`~smplify.io.options.OutputOptions` (``views``, ``world``, drawing), or ``None``.
        renderer: a renderer to reuse.
    Returns:
        ``{file name: path}``.
    """
    if not appearance.wanted or not vertices:
        return {}
    from smplify.render.renderer import get_renderer
    from smplify.render.scene import group_up
    from smplify.render.textured_views import render_textured_overlay, render_textured_side, textured_mesh
    from smplify.render.views import body_up_vectors

    r = renderer or get_renderer(getattr(options, "renderer", "auto"))
    idx = [i for i, p in enumerate(result.people) if p.ok]
    apps = extract_appearance(image_bgr, vertices, faces, result.camera, body=body, options=appearance, renderer=r,
                              masks=[_mask(result.people[i], result.camera) for i in idx])
    split = body_uv_layout(body).split() if appearance.texture else None
    world = bool(getattr(options, "world", False))
    out: dict[str, Path] = {}
    for i, v, a in zip(idx, vertices, apps):
        out.update(write_person_appearance(out_dir, i, v, faces, a, split, colors=appearance.vertex_colors,
                                           world=world))
    views = set(getattr(options, "views", ("overlay", "side")))
    if appearance.texture and views & {"overlay", "side", "report"}:
        meshes = [textured_mesh(v, split.vertex, split.uv, split.faces, a.texture.image) for v, a in zip(vertices, apps)]
        d = Path(out_dir)
        if views & {"overlay", "report"}:
            pic = render_textured_overlay(image_bgr, meshes, result.camera, options, r)
            out["overlay_textured.png"] = atomic_write_bytes(d / "overlay_textured.png", png_bytes(pic, rgb=False))
        if views & {"side", "report"}:
            up = group_up(body_up_vectors([result.people[i] for i in idx]))
            pic = render_textured_side(meshes, result.camera, options, up, r)
            out["side_textured.png"] = atomic_write_bytes(d / "side_textured.png", png_bytes(pic, rgb=False))
    return out
