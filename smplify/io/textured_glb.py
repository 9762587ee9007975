"""Textured GLB (binary glTF 2.0) of one person.

glTF's conventions: metres, +Y up, +Z towards the viewer (the camera's OpenCV axes turned 180
degrees about x by :func:`smplify.io.mesh_files.camera_to_world`, which every GLB smplify writes
uses), counter-clockwise front faces, unit per-vertex normals, texture coordinates with
``(0, 0)`` at the image's top-left. The texture is embedded as PNG in a matte material
(metallic 0, roughness 1).

The container is written here rather than by trimesh, which re-encodes the texture through
PIL's PNG encoder (about 0.5 s for 1024 x 1024); here the PNG is encoded once, quickly, and the
same bytes go into the OBJ's texture file.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np

from smplify.errors import OutputError
from smplify.io.atomic import atomic_write_bytes
from smplify.io.mesh_files import camera_to_world
from smplify.render.scene import vertex_normals

__all__ = ["textured_glb_bytes", "write_textured_glb"]

_FLOAT, _UINT = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def _pad(b: bytes, fill: bytes = b"\0") -> bytes:
    return b + fill * (-len(b) % 4)


def _tree(n_vert: int, n_idx: int, views: list[tuple[int, int, int | None]], pmin, pmax) -> dict:
    acc = [{"bufferView": 0, "componentType": _FLOAT, "count": n_vert, "type": "VEC3",
            "min": pmin, "max": pmax},
           {"bufferView": 1, "componentType": _FLOAT, "count": n_vert, "type": "VEC3"},
           {"bufferView": 2, "componentType": _FLOAT, "count": n_vert, "type": "VEC2"},
           {"bufferView": 3, "componentType": _UINT, "count": n_idx, "type": "SCALAR"}]
    bv = [{"buffer": 0, "byteOffset": o, "byteLength": n, **({"target": t} if t else {})} for o, n, t in views]
    return {
        "asset": {"version": "2.0", "generator": "smplify"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "person"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
                                    "indices": 3, "material": 0, "mode": 4}]}],
        "materials": [{"name": "smplify_texture", "pbrMetallicRoughness": {
            "baseColorTexture": {"index": 0}, "metallicFactor": 0.0, "roughnessFactor": 1.0}}],
        "textures": [{"sampler": 0, "source": 0}],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071}],
        "images": [{"bufferView": 4, "mimeType": "image/png"}],
        "accessors": acc, "bufferViews": bv,
        "buffers": [{"byteLength": views[-1][0] + views[-1][1]}],
    }


def textured_glb_bytes(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, texture_png: bytes) -> bytes:
    """GLB bytes of a seam-split mesh.

    Args:
        vertices: ``(T, 3)`` camera-space (OpenCV) vertices, metres, one per (vertex, uv) pair.
        faces: ``(F, 3)`` counter-clockwise (outward) triangles over them.
        uv: ``(T, 2)`` glTF texture coordinates.
        texture_png: the texture, PNG-encoded.
    """
    v = camera_to_world(vertices).astype(np.float32)
    f = np.asarray(faces, np.int64)
    n = vertex_normals(v, f).astype(np.float32)
    blobs = [v.tobytes(), n.tobytes(), np.asarray(uv, np.float32).tobytes(), f.astype(np.uint32).tobytes(),
             bytes(texture_png)]
    views, off = [], 0
    for b, t in zip(blobs, (_ARRAY_BUFFER, _ARRAY_BUFFER, _ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER, None)):
        views.append((off, len(b), t))
        off += len(_pad(b))
    tree = _tree(len(v), f.size, views, v.min(0).tolist(), v.max(0).tolist())
    js = _pad(json.dumps(tree, separators=(",", ":")).encode(), b" ")
    binary = b"".join(_pad(b) for b in blobs)
    total = 12 + 8 + len(js) + 8 + len(binary)
    return b"".join([struct.pack("<4sII", b"glTF", 2, total), struct.pack("<I4s", len(js), b"JSON"), js,
                     struct.pack("<I4s", len(binary), b"BIN\0"), binary])


def write_textured_glb(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray,
                       texture_png: bytes) -> Path:
    """Write :func:`textured_glb_bytes` to ``path`` atomically; returns ``Path(path)``."""
    if len(vertices) == 0 or len(faces) == 0:
        raise OutputError(f"cannot export {str(path)!r}: the mesh is empty")
    return atomic_write_bytes(path, textured_glb_bytes(vertices, faces, uv, texture_png))
