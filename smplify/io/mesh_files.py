"""Mesh files (OBJ, PLY, GLB), placed where the person is.

OBJ and PLY: by default the vertices are exactly the fit's camera-space vertices, translation
included, in OpenCV camera axes (x right, y down, z forward into the scene, metres; the camera is
at the origin), as in ``result.npz``. Several people written this way stand in the same places
as in the photo. With ``world=True`` they are turned 180 degrees about x: x right, y up, z
towards the viewer (camera still at the origin looking down -z), which Blender's importers expect.

GLB follows glTF, whose axes are always +Y up (:mod:`smplify.io.gltf`): the same 180 degree turn,
so the people open head-up in every glTF viewer, with unit vertex normals and a material of the
person's colour.

OBJ files carry positions, normals and faces (no colours, for the widest compatibility); PLY also
carries the person's colour as vertex colours (:mod:`smplify.io.ply_bytes`).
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


def camera_to_world(vertices: np.ndarray) -> np.ndarray:
    """``(V, 3)`` OpenCV camera coordinates -> y-up (x right, y up, z towards the viewer), the
    axes of glTF (:func:`smplify.io.gltf.camera_to_gltf`)."""
    from smplify.io.gltf import camera_to_gltf

    return camera_to_gltf(vertices)


_FACE_LINES: dict[tuple[int, int], str] = {}


def _face_lines(f: np.ndarray) -> str:
    """The OBJ ``f`` lines of ``faces``: the same for every person of a body model, so formatted once."""
    key = (len(f), hash(f.tobytes()))
    if key not in _FACE_LINES:
        ff = np.repeat(f + 1, 2, axis=1)
        _FACE_LINES.clear()
        _FACE_LINES[key] = ("f %d//%d %d//%d %d//%d\n" * len(f)) % tuple(ff.ravel().tolist())
    return _FACE_LINES[key]


def _obj_bytes(v: np.ndarray, f: np.ndarray, n: np.ndarray) -> bytes:
    """Wavefront OBJ with positions (1e-8 m), vertex normals and faces (numbers formatted by numpy)."""
    from smplify.io.fixed_text import fixed_lines

    return b"".join([
        b"# smplify mesh: metres, OpenCV camera axes (x right, y down, z forward) unless written with\n"
        b"# --world (x right, y up, z towards the viewer)\n",
        fixed_lines("v", v, 8),
        fixed_lines("vn", n, 6),
        _face_lines(np.asarray(f, np.int64)).encode(),
    ])


def _mesh_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, suffix: str,
                color: tuple[float, float, float] | None) -> bytes:
    if suffix == ".obj":
        return _obj_bytes(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), normals)
    if suffix == ".ply":
        from smplify.io.ply_bytes import ply_bytes

        rgb = (0.35, 0.55, 0.95) if color is None else color
        rgba = np.tile(np.array([*(int(round(255 * c)) for c in rgb), 255], np.uint8), (len(vertices), 1))
        return ply_bytes(vertices, faces, normals, rgba)
    raise ConfigError(f"unknown mesh format {suffix!r}: use one of {', '.join(MESH_SUFFIXES)}")


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, *, world: bool = False,
               color: tuple[float, float, float] | None = None, normals: np.ndarray | None = None) -> Path:
    """Write one mesh; the format comes from the suffix (``.obj``, ``.ply``, ``.glb``).

    Args:
        path: output file.
        vertices: ``(V, 3)`` camera-space vertices, metres, OpenCV axes (translation included).
        faces: ``(F, 3)`` triangle indices.
        world: OBJ/PLY in y-up axes (see the module docstring); GLB is always glTF's y-up.
        color: RGB in [0, 1]: PLY vertex colours, GLB material; or ``None``.
        normals: ``(V, 3)`` camera-space unit vertex normals, or ``None`` (computed from the faces).
    Returns:
        ``Path(path)``.

    Raises:
        ConfigError: unknown suffix. OutputError: the file cannot be written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ConfigError(f"unknown mesh format {suffix!r} for {str(path)!r}: use one of {', '.join(MESH_SUFFIXES)}")
    if normals is None:
        from smplify.render.scene import vertex_normals

        normals = vertex_normals(vertices, faces)
    try:
        if suffix == ".glb":
            from smplify.io.gltf import camera_to_gltf, glb_bytes

            # a rotation turns the normals as it turns the positions
            data = glb_bytes(camera_to_gltf(vertices), faces, camera_to_gltf(normals), color, path.stem)
        else:
            v, n = (camera_to_world(vertices), camera_to_world(normals)) if world else (vertices, normals)
            data = _mesh_bytes(np.asarray(v, np.float32), faces, n, suffix, color)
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
    from smplify.render.scene import vertex_normals

    out: dict[str, Path] = {}
    for k, (i, v) in enumerate(zip(person_index, vertices)):
        normals = vertex_normals(v, faces)  # once per person for all its formats
        for fmt in formats:
            name = f"person_{i}.{fmt}"
            out[name] = write_mesh(Path(out_dir) / name, v, faces, world=world,
                                   color=None if colors is None else colors[k], normals=normals)
    return out
