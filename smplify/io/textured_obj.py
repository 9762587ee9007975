"""Textured Wavefront OBJ: ``NAME.obj`` + ``NAME.mtl`` + ``NAME.png``, side by side.

Axes as :mod:`smplify.io.mesh_files` writes them (OpenCV camera axes, or y-up with ``world``).
``vt`` lines carry OBJ's texture convention (``v`` up from the image's bottom row); faces are
``v/vt/vn``; the material names the PNG by its file name, so the three files move together.
The PNG and the MTL are written before the OBJ, so an OBJ on disk always finds its material.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from smplify.errors import OutputError
from smplify.io.atomic import atomic_write_bytes, atomic_write_text
from smplify.io.mesh_files import camera_to_world
from smplify.render.scene import vertex_normals

__all__ = ["write_textured_obj", "textured_obj_text", "png_bytes"]


def png_bytes(image: np.ndarray, *, rgb: bool = True) -> bytes:
    """PNG of an ``(H, W, 3)`` uint8 image, RGB (``rgb=False``: OpenCV's BGR)."""
    img = np.ascontiguousarray(image)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if rgb else img,
                           [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise OutputError("cannot encode the texture as PNG")
    return buf.tobytes()


def textured_obj_text(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, mtl_name: str) -> str:
    """OBJ text of a seam-split mesh: ``(T, 3)`` vertices, ``(F, 3)`` faces, ``(T, 2)`` glTF uv."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    n = vertex_normals(v, f).astype(np.float64)
    t = np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1).astype(np.float64)
    ff = np.repeat(f + 1, 3, axis=1)
    return "".join([
        "# smplify textured mesh: metres; axes as written (OpenCV camera axes, or y-up with --world)\n",
        f"mtllib {mtl_name}\n",
        ("v %.8f %.8f %.8f\n" * len(v)) % tuple(v.ravel().tolist()),
        ("vt %.6f %.6f\n" * len(t)) % tuple(t.ravel().tolist()),
        ("vn %.6f %.6f %.6f\n" * len(n)) % tuple(n.ravel().tolist()),
        "usemtl smplify_texture\n",
        ("f %d/%d/%d %d/%d/%d %d/%d/%d\n" * len(f)) % tuple(ff.ravel().tolist()),
    ])


def write_textured_obj(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray,
                       texture_png: bytes, *, world: bool = False) -> dict[str, Path]:
    """Write ``path`` (``.obj``) with its ``.mtl`` and ``.png`` beside it.

    Args:
        path: the OBJ file; the material and texture take its name with ``.mtl`` / ``.png``.
        vertices: ``(T, 3)`` camera-space vertices of the seam-split mesh, metres.
        faces, uv: its ``(F, 3)`` faces and ``(T, 2)`` glTF texture coordinates.
        texture_png: the texture, PNG-encoded (:func:`png_bytes`).
        world: y-up axes (see :mod:`smplify.io.mesh_files`).
    Returns:
        ``{file name: path}`` for the three files.
    """
    path = Path(path)
    png, mtl = path.with_suffix(".png"), path.with_suffix(".mtl")
    v = camera_to_world(vertices) if world else np.asarray(vertices, np.float32)
    out = {png.name: atomic_write_bytes(png, texture_png)}
    out[mtl.name] = atomic_write_text(mtl, (
        "# smplify material: the texture made from the image\n"
        "newmtl smplify_texture\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n"
        f"map_Kd {png.name}\n"))
    out[path.name] = atomic_write_text(path, textured_obj_text(v, faces, uv, mtl.name))
    return out
