"""PLY (binary) with per-vertex colours and normals, through trimesh.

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
    import trimesh
    from trimesh.exchange.ply import export_ply

    v = camera_to_world(vertices) if world else np.asarray(vertices, np.float32)
    c = np.asarray(colors_rgb, np.uint8)
    if c.shape != (len(v), 3):
        raise OutputError(f"cannot write {str(path)!r}: colours {c.shape} for {len(v)} vertices")
    m = trimesh.Trimesh(vertices=np.asarray(v, np.float64), faces=np.asarray(faces, np.int64),
                        vertex_colors=np.concatenate([c, np.full((len(c), 1), 255, np.uint8)], 1),
                        process=False, validate=False)
    return atomic_write_bytes(path, export_ply(m, encoding="binary", vertex_normal=True))
