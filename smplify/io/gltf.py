"""glTF 2.0 binary (``.glb``) meshes, and the one camera -> glTF axis conversion.

glTF's axes are +Y up, +Z towards the viewer (an asset's front faces +Z), right-handed, metres.
A fit's camera space is OpenCV's (x right, y down, z forward into the scene); turned 180 degrees
about x (:func:`camera_to_gltf`) it becomes glTF's with the camera at the origin looking down -Z,
so every person stands head-up where the photo shows them. Textured or coloured exports call
:func:`camera_to_gltf` for positions and normals alike (a rotation: the faces' winding, counter-
clockwise seen from outside, is kept).

:func:`glb_bytes` writes one mesh with positions, unit vertex normals, triangle indices and a
material of the person's colour; a few lines of ``struct`` and ``json`` instead of trimesh's
exporter, whose import (through scipy.spatial) costs a single-photo process about 0.3 s.
"""

from __future__ import annotations

import json
import struct

import numpy as np

__all__ = ["CV_TO_GLTF", "camera_to_gltf", "glb_bytes"]

#: OpenCV camera axes -> glTF axes: a 180 degree rotation about x.
CV_TO_GLTF = np.diag([1.0, -1.0, -1.0])

_FLOAT, _UINT, _ARRAY, _ELEMENTS = 5126, 5125, 34962, 34963


def camera_to_gltf(points: np.ndarray) -> np.ndarray:
    """``(..., 3)`` OpenCV camera-space points or directions -> glTF axes, float32."""
    return (np.asarray(points, np.float64) @ CV_TO_GLTF.T).astype(np.float32)


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def glb_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
              color: tuple[float, float, float] | None = None, name: str = "person") -> bytes:
    """One mesh as a glTF 2.0 binary file.

    Args:
        vertices: ``(V, 3)`` positions in glTF axes, metres.
        faces: ``(F, 3)`` triangle indices, counter-clockwise seen from outside.
        normals: ``(V, 3)`` vertex normals in glTF axes (normalised here).
        color: RGB in [0, 1] of the material, or ``None`` (light grey).
        name: the node's, mesh's and material's name.
    Returns:
        the ``.glb`` file's bytes.
    """
    v = np.ascontiguousarray(vertices, np.float32)
    n = np.asarray(normals, np.float64)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 1e-12, n / np.maximum(length, 1e-12), [0.0, 1.0, 0.0]).astype(np.float32)
    f = np.ascontiguousarray(faces, np.uint32).reshape(-1)
    blobs = [v.tobytes(), n.tobytes(), f.tobytes()]
    views, offset = [], 0
    for blob, target in zip(blobs, (_ARRAY, _ARRAY, _ELEMENTS)):
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(blob), "target": target})
        offset += len(blob) + (-len(blob) % 4)
    rgb = [float(c) for c in (color if color is not None else (0.8, 0.8, 0.8))]
    doc = {
        "asset": {"version": "2.0", "generator": "smplify"},
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"name": name, "primitives": [
            {"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "material": 0, "mode": 4}]}],
        "materials": [{"name": name, "pbrMetallicRoughness": {
            "baseColorFactor": [*rgb, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7}}],
        "accessors": [
            {"bufferView": 0, "componentType": _FLOAT, "count": len(v), "type": "VEC3",
             "min": v.min(0).tolist(), "max": v.max(0).tolist()},
            {"bufferView": 1, "componentType": _FLOAT, "count": len(n), "type": "VEC3"},
            {"bufferView": 2, "componentType": _UINT, "count": len(f), "type": "SCALAR"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": offset}],
    }
    js = _pad(json.dumps(doc, separators=(",", ":")).encode(), b" ")
    binary = b"".join(_pad(b, b"\0") for b in blobs)
    total = 12 + 8 + len(js) + 8 + len(binary)
    return b"".join([struct.pack("<III", 0x46546C67, 2, total), struct.pack("<II", len(js), 0x4E4F534A), js,
                     struct.pack("<II", len(binary), 0x004E4942), binary])
