"""The clothing layer's files of one fitted image (``smplify fit --mask auto --clothing``).

Per person with a usable mask (:func:`smplify.fitting.clothing.clothe_people`): the clothed mesh
``person_<i>_clothed.<fmt>`` in each ``--mesh-format`` (obj / glb / ply as the body's; the body's
faces, its vertices moved by the layer; y-up with ``--world``) and, always,
``person_<i>_clothing.npz`` (``offsets (V, 3)``: the rest-pose offsets, metres, that
``body(**params, rest_offsets=offsets[None])`` re-poses; ``normal_offsets (V,)``: metres along
the posed normals). With the overlay / side view asked for, ``overlay_clothed.png`` and
``side_clothed.png`` draw the clothed meshes (people without a layer as their bodies). The body
result (``result.json``, ``person_<i>.*``, ``overlay.png``) is the undressed body, unchanged.
:func:`smplify.io.clothing_files.read_clothing` (through :func:`smplify.io.load_result`) reads the npz files back.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smplify.fitting.result import FitResult
from smplify.io.clothing_files import CLOTHING_NPZ
from smplify.io.mesh_files import write_mesh
from smplify.io.options import OutputOptions
from smplify.io.result_files import result_vertices
from smplify.util.atomic import atomic_save_npz

__all__ = ["write_clothing_outputs"]


def write_clothing_outputs(result: FitResult, image_bgr: np.ndarray | None, out_dir: str | os.PathLike, body,
                           options: OutputOptions | None = None) -> dict[str, Path]:
    """Fit and write the clothing layers of ``result``'s people (see the module docstring); returns
    ``{file name: path}`` (empty when nobody has a usable mask)."""
    from smplify.fitting.clothing import clothe_people
    from smplify.io.outputs import render_result_views, write_png
    from smplify.render.colors import person_color

    opts = options or OutputOptions()
    out = Path(out_dir)
    layers = clothe_people(body, result)
    faces = body.faces.detach().cpu().numpy()
    paths: dict[str, Path] = {}
    for i, layer in enumerate(layers):
        if layer is None:
            continue
        p = result.people[i]
        col = person_color(p.track_id if p.track_id is not None else i, opts.colors)
        for fmt in opts.mesh_formats:
            name = f"person_{i}_clothed.{fmt}"
            paths[name] = write_mesh(out / name, layer.vertices, faces, world=opts.world, color=col)
        paths[CLOTHING_NPZ.format(i)] = atomic_save_npz(out / CLOTHING_NPZ.format(i), {
            "offsets": layer.offsets.astype(np.float32), "normal_offsets": layer.normal_offsets.astype(np.float32)})
    views = tuple(v for v in ("overlay", "side") if v in opts.views)
    if paths and views:
        ok_idx = [i for i, p in enumerate(result.people) if p.ok]
        bodies = result_vertices(result, body)
        verts = [layers[i].vertices if layers[i] is not None else v for i, v in zip(ok_idx, bodies)]
        pics, _ = render_result_views(result, image_bgr, verts, faces, _views(opts, views))
        for name, pic in pics.items():
            paths[f"{name}_clothed.png"] = write_png(out / f"{name}_clothed.png", pic)
    return paths


def _views(opts: OutputOptions, views: tuple[str, ...]) -> OutputOptions:
    import dataclasses

    return dataclasses.replace(opts, views=views)

