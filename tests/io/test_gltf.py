"""person_<i>.glb follows glTF: +Y up, unit outward normals, a well-formed binary container."""

from __future__ import annotations

import json
import struct

import numpy as np
import trimesh

from smplify.io.gltf import camera_to_gltf, glb_bytes
from smplify.io.mesh_files import write_mesh


def _standing_figure_in_camera_space() -> tuple[np.ndarray, np.ndarray]:
    """A capsule-ish figure 3 m in front of an OpenCV camera: head at small y (up in the image)."""
    s = trimesh.creation.capsule(height=1.4, radius=0.2, count=[12, 12])  # along z, CCW outward
    v = s.vertices @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float).T  # z -> -y: head at y < 0
    v[:, 2] += 3.0
    head = v[:, 1].argmin()
    return v.astype(np.float32), np.asarray(s.faces), head


def _chunks(data: bytes) -> tuple[dict, bytes]:
    magic, version, total = struct.unpack_from("<III", data, 0)
    assert (magic, version, total) == (0x46546C67, 2, len(data))
    n_js, kind = struct.unpack_from("<II", data, 12)
    assert kind == 0x4E4F534A and n_js % 4 == 0
    doc = json.loads(data[20:20 + n_js])
    n_bin, kind = struct.unpack_from("<II", data, 20 + n_js)
    assert kind == 0x004E4942 and n_bin % 4 == 0
    return doc, data[28 + n_js:28 + n_js + n_bin]


def test_the_glb_opens_head_up_with_unit_outward_normals(tmp_path):
    v, f, head = _standing_figure_in_camera_space()
    path = write_mesh(tmp_path / "person_0.glb", v, f, color=(0.2, 0.5, 0.9))
    mesh = trimesh.load(path, force="mesh")
    assert np.allclose(mesh.vertices, camera_to_gltf(v), atol=1e-6)
    assert mesh.vertices[head, 1] == mesh.vertices[:, 1].max()  # the head is the highest point: +Y up
    doc, binary = _chunks(path.read_bytes())
    prim = doc["meshes"][0]["primitives"][0]
    acc = doc["accessors"][prim["attributes"]["NORMAL"]]
    view = doc["bufferViews"][acc["bufferView"]]
    n = np.frombuffer(binary, np.float32, acc["count"] * 3, view["byteOffset"]).reshape(-1, 3)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    centre = mesh.vertices.mean(0)
    assert ((mesh.vertices - centre) * n).sum(1).min() > 0  # every normal points outwards
    assert doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"][:3] == [0.2, 0.5, 0.9]


def test_the_container_is_consistent():
    v, f, _ = _standing_figure_in_camera_space()
    g = camera_to_gltf(v)
    doc, binary = _chunks(glb_bytes(g, f, camera_to_gltf(v - v.mean(0))))
    assert doc["asset"]["version"] == "2.0" and doc["buffers"][0]["byteLength"] == len(binary)
    pos = doc["accessors"][0]
    assert pos["min"] == g.min(0).tolist() and pos["max"] == g.max(0).tolist() and pos["count"] == len(v)
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0 and view["byteOffset"] + view["byteLength"] <= len(binary)
    idx = doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]
    assert idx["componentType"] == 5125 and idx["count"] == f.size


def test_obj_stays_in_camera_space(tmp_path):
    v, f, _ = _standing_figure_in_camera_space()
    obj = trimesh.load(write_mesh(tmp_path / "p.obj", v, f), force="mesh", process=False)
    assert np.allclose(obj.vertices, v, atol=1e-6)


def test_the_glb_passes_the_khronos_validator(tmp_path):
    import json as _json
    import os
    import shutil
    import subprocess
    from pathlib import Path

    import pytest

    vdir = next((Path(d) for d in (os.environ.get("GLTF_VALIDATOR_DIR"), Path(__file__).resolve().parents[2])
                 if d and (Path(d) / "node_modules" / "gltf-validator").is_dir()), None)
    if vdir is None or shutil.which("node") is None:
        pytest.skip("Khronos' glTF validator is not installed (npm install gltf-validator; GLTF_VALIDATOR_DIR)")
    v, f, _ = _standing_figure_in_camera_space()
    path = write_mesh(tmp_path / "person_0.glb", v, f, color=(0.2, 0.5, 0.9))
    js = ("const v=require('gltf-validator');const fs=require('fs');"
          "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[1]))).then(r=>"
          "console.log(JSON.stringify(r.issues))).catch(e=>{console.error(e);process.exit(2)})")
    out = subprocess.run(["node", "-e", js, str(path)], cwd=vdir, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    issues = _json.loads(out.stdout)
    assert (issues["numErrors"], issues["numWarnings"], issues["numHints"]) == (0, 0, 0), issues["messages"][:5]
