"""PLY (binary) with per-vertex colours and normals (:mod:`smplify.io.ply_bytes`).

Axes as :mod:`smplify.io.mesh_files` writes them (OpenCV camera axes, or y-up with ``world``).
Colours are the image's, per vertex (``red green blue alpha`` uchar properties), which
MeshLab, Blender and CloudCompare show directly.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smplify.errors import OutputError
from smplify.io.atomic import atomic_write_bytes
from smplify.io.mesh_files import camera_to_world

__all__ = ["write_colored_ply"]


def write_colored_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, colors_rgb: np.ndarray,
                      *, world: bool = False) -> Path:
    """Write ``(V, 3)`` camera-space vertices, ``(F, 3)`` faces and ``(V, 3)`` uint8 RGB colours."""
    from smplify.io.ply_bytes import ply_bytes
    from smplify.render.scene import vertex_normals

    v = camera_to_world(vertices) if world else np.asarray(vertices, np.float32)
    c = np.asarray(colors_rgb, np.uint8)
    if c.shape != (len(v), 3):
        raise OutputError(f"cannot write {str(path)!r}: colours {c.shape} for {len(v)} vertices")
    rgba = np.concatenate([c, np.full((len(c), 1), 255, np.uint8)], 1)
    return atomic_write_bytes(path, ply_bytes(v, faces, vertex_normals(v, faces), rgba))
