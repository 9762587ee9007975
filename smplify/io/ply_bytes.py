"""Binary PLY of a triangle mesh with vertex normals and RGBA vertex colours, encoded by numpy.

The layout is the one trimesh, MeshLab, Blender and CloudCompare read (little-endian floats
``x y z nx ny nz``, uchar ``red green blue alpha``, faces as ``list uchar int``). It is written
here rather than through ``trimesh.exchange.ply`` because importing trimesh costs about 0.5 s of
CPU, a twentieth of a whole ``smplify register`` process, for what is one structured array per
element; ``tests/io/test_ply_bytes.py`` reads every file back with trimesh.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ply_bytes"]

_VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4"),
                    ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")])
_FACE = np.dtype([("n", "u1"), ("i", "<i4", (3,))])


def ply_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, rgba: np.ndarray) -> bytes:
    """Encode one mesh.

    Args:
        vertices: ``(V, 3)`` positions (any units; written as float32).
        faces: ``(F, 3)`` vertex indices in ``[0, V)``.
        normals: ``(V, 3)`` unit vertex normals.
        rgba: ``(V, 4)`` uint8 colours.
    Returns:
        The whole file.

    Raises:
        ValueError: arrays of the wrong shape, or face indices outside the vertices.
    """
    v, n, c = np.asarray(vertices), np.asarray(normals), np.asarray(rgba)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or n.shape != v.shape or c.shape != (len(v), 4) or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"a PLY mesh needs (V, 3) vertices and normals, (V, 4) colours and (F, 3) faces, "
                         f"got {v.shape}, {n.shape}, {c.shape}, {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"face indices outside the {len(v)} vertices")
    vert = np.empty(len(v), _VERTEX)
    for i, k in enumerate("xyz"):
        vert[k] = v[:, i]
        vert["n" + k] = n[:, i]
    for i, k in enumerate(("red", "green", "blue", "alpha")):
        vert[k] = c[:, i]
    face = np.empty(len(f), _FACE)
    face["n"] = 3
    face["i"] = f
    header = ("ply\nformat binary_little_endian 1.0\ncomment written by smplify\n"
              f"element vertex {len(v)}\n"
              + "".join(f"property float {k}\n" for k in ("x", "y", "z", "nx", "ny", "nz"))
              + "".join(f"property uchar {k}\n" for k in ("red", "green", "blue", "alpha"))
              + f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    return header.encode("ascii") + vert.tobytes() + face.tobytes()
