"""Mesh files (OBJ, PLY, GLB) through trimesh, placed where the person is.

Coordinates: by default the vertices are exactly the fit's camera-space vertices, translation
included, in OpenCV camera axes (x right, y down, z forward into the scene, metres; the camera is
at the origin). Several people written this way stand in the same places as in the photo.

With ``world=True`` they are turned 180 degrees about x: x right, y up, z towards the viewer (the
OpenGL / glTF convention, camera still at the origin looking down -z). Blender's glTF and OBJ
importers expect y-up files and turn them into its z-up world, so the people stand upright there.

OBJ files carry positions, normals and faces (no colours, for the widest compatibility); PLY and
GLB also carry the person's colour as vertex colours.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from smplify.errors import ConfigError, OutputError
from smplify.util.atomic import atomic_write_bytes

__all__ = ["write_mesh", "write_person_meshes", "camera_to_world", "MESH_SUFFIXES"]

MESH_SUFFIXES = (".obj", ".ply", ".glb")
#: Camera (OpenCV) -> y-up "world" axes: a 180 degree rotation about x.
CV_TO_YUP = np.diag([1.0, -1.0, -1.0])


def camera_to_world(vertices: np.ndarray) -> np.ndarray:
    """``(V, 3)`` OpenCV camera coordinates -> y-up (x right, y up, z towards the viewer)."""
    return (np.asarray(vertices, np.float64) @ CV_TO_YUP.T).astype(np.float32)


def _obj_bytes(v: np.ndarray, f: np.ndarray) -> bytes:
    """Wavefront OBJ with positions (1e-8 m), vertex normals and faces (5x faster than trimesh's)."""
    from smplify.render.scene import vertex_normals

    n = vertex_normals(v, f).astype(np.float64)
    ff = np.repeat(f + 1, 2, axis=1)
    return "".join([
        "# smplify mesh: metres, OpenCV camera axes (x right, y down, z forward) unless written with\n"
        "# --world (x right, y up, z towards the viewer)\n",
        ("v %.8f %.8f %.8f\n" * len(v)) % tuple(v.ravel().tolist()),
        ("vn %.6f %.6f %.6f\n" * len(n)) % tuple(n.ravel().tolist()),
        ("f %d//%d %d//%d %d//%d\n" * len(f)) % tuple(ff.ravel().tolist()),
    ]).encode()


def _mesh_bytes(vertices: np.ndarray, faces: np.ndarray, suffix: str,
                color: tuple[float, float, float] | None) -> bytes:
    import trimesh
    from trimesh.exchange.ply import export_ply

    if suffix == ".obj":
        return _obj_bytes(np.asarray(vertices, np.float64), np.asarray(faces, np.int64))
    m = trimesh.Trimesh(vertices=np.asarray(vertices, np.float64), faces=np.asarray(faces, np.int64),
                        process=False, validate=False)
    if color is not None:
        rgba = np.array([*(int(round(255 * c)) for c in color), 255], np.uint8)
        m.visual.vertex_colors = np.tile(rgba, (len(m.vertices), 1))
    if suffix == ".ply":
        return export_ply(m, encoding="binary", vertex_normal=True)
    if suffix == ".glb":
        return m.export(file_type="glb")
    raise ConfigError(f"unknown mesh format {suffix!r}: use one of {', '.join(MESH_SUFFIXES)}")


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, *, world: bool = False,
               color: tuple[float, float, float] | None = None) -> Path:
    """Write one mesh; the format comes from the suffix (``.obj``, ``.ply``, ``.glb``).

    Args:
        path: output file.
        vertices: ``(V, 3)`` camera-space vertices, metres, OpenCV axes (translation included).
        faces: ``(F, 3)`` triangle indices.
        world: write y-up axes (see the module docstring).
        color: RGB in [0, 1] for PLY/GLB vertex colours, or ``None``.
    Returns:
        ``Path(path)``.

    Raises:
        ConfigError: unknown suffix. OutputError: the file cannot be written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ConfigError(f"unknown mesh format {suffix!r} for {str(path)!r}: use one of {', '.join(MESH_SUFFIXES)}")
    v = camera_to_world(vertices) if world else np.asarray(vertices, np.float32)
    try:
        data = _mesh_bytes(v, faces, suffix, color)
    except (ValueError, TypeError) as e:
        raise OutputError(f"cannot export mesh {str(path)!r}: {e}") from e
    return atomic_write_bytes(path, data)


def write_person_meshes(out_dir: str | os.PathLike, vertices: Sequence[np.ndarray], faces: np.ndarray,
                        person_index: Sequence[int], formats: Sequence[str], *, world: bool = False,
                        colors: Sequence[tuple[float, float, float]] | None = None) -> dict[str, Path]:
    """Write ``person_<i>.<fmt>`` for every fitted person and format.

    Args:
        out_dir: existing folder.
        vertices: per fitted person ``(V, 3)`` camera-space vertices.
        faces: ``(F, 3)``.
        person_index: each fitted person's index in ``result.people`` (the ``<i>`` in the name).
        formats: e.g. ``("obj", "glb")``.
        world: y-up axes (see the module docstring).
        colors: per fitted person RGB in [0, 1] (PLY/GLB), or ``None``.
    Returns:
        ``{file name: path}``.
    """
    out: dict[str, Path] = {}
    for k, (i, v) in enumerate(zip(person_index, vertices)):
        for fmt in formats:
            name = f"person_{i}.{fmt}"
            out[name] = write_mesh(Path(out_dir) / name, v, faces, world=world,
                                   color=None if colors is None else colors[k])
    return out
