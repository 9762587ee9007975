"""Textured GLB, OBJ + MTL + PNG and coloured PLY: they reload in trimesh with their texture,
coordinates and colours, follow glTF's axes, and pass Khronos' glTF validator where installed
(``npm install gltf-validator``; set ``GLTF_VALIDATOR_DIR`` to the folder holding node_modules)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh

from smplify.appearance.body_uv import body_uv_layout
from smplify.appearance.extract import extract_appearance
from smplify.appearance.options import AppearanceOptions
from smplify.io.appearance_outputs import write_person_appearance
from smplify.io.textured_obj import png_bytes
from smplify.render.software_renderer import SoftwareRenderer
from appearance_synth import CAM, anny, photo, posed_vertices, truth_texture


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    body = anny()
    v = posed_vertices(body)
    img, mask = photo(body, v, truth_texture(256))
    app = extract_appearance(img, [v], body.faces.numpy(), CAM, body=body, renderer=SoftwareRenderer(), masks=[mask],
                             options=AppearanceOptions(texture=True, vertex_colors=True, texture_size=256))[0]
    d = tmp_path_factory.mktemp("app")
    files = write_person_appearance(d, 3, v, body.faces.numpy(), app, body_uv_layout(body).split())
    return body, v, app, d, files


def test_file_set(written):
    *_, d, files = written
    assert sorted(files) == ["person_3_colors.ply", "person_3_textured.glb", "person_3_textured.mtl",
                             "person_3_textured.obj", "person_3_textured.png"]
    assert not [p for p in d.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_glb_reloads_textured_and_y_up(written):
    body, v, app, d, _ = written
    m = trimesh.load(d / "person_3_textured.glb", force="mesh", process=False)
    s = body_uv_layout(body).split()
    assert m.vertices.shape == (len(s.vertex), 3) and np.array_equal(m.faces, s.faces)
    assert np.allclose(m.vertices, v[s.vertex] * [1, -1, -1], atol=1e-6)  # OpenCV -> glTF: +Y up
    head, feet = m.vertices[:, 1].max(), m.vertices[:, 1].min()
    assert head - feet > 1.4 and m.vertices[:, 1].argmax() != m.vertices[:, 1].argmin()
    uv = np.asarray(m.visual.uv)
    assert np.allclose(uv[:, 1], 1.0 - s.uv[:, 1], atol=1e-6)  # trimesh reports OBJ's v-up convention
    tex = np.asarray(m.visual.material.baseColorTexture.convert("RGB"))
    assert np.array_equal(tex, app.texture.image)
    n = np.asarray(m.vertex_normals)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-3)
    assert (np.einsum("ij,ij->i", n, m.vertices - m.vertices.mean(0)) > 0).mean() > 0.5  # outward


def test_obj_mtl_png_reload(written):
    body, v, app, d, _ = written
    assert "map_Kd person_3_textured.png" in (d / "person_3_textured.mtl").read_text()
    m = trimesh.load(d / "person_3_textured.obj", force="mesh", process=False)
    s = body_uv_layout(body).split()
    assert np.allclose(m.vertices, v[s.vertex], atol=1e-6)        # OpenCV camera axes, as the other OBJs
    assert np.allclose(np.asarray(m.visual.uv), np.stack([s.uv[:, 0], 1 - s.uv[:, 1]], 1), atol=1e-5)
    assert np.array_equal(np.asarray(m.visual.material.image.convert("RGB")), app.texture.image)


def test_ply_reloads_with_vertex_colors(written):
    body, v, app, d, _ = written
    m = trimesh.load(d / "person_3_colors.ply", process=False)
    assert np.allclose(m.vertices, v, atol=1e-6) and np.array_equal(m.faces, body.faces.numpy())
    assert np.array_equal(np.asarray(m.visual.vertex_colors)[:, :3], app.vertex.colors)


def _validator_dir() -> Path | None:
    for d in (os.environ.get("GLTF_VALIDATOR_DIR"), Path(__file__).resolve().parents[2]):
        if d and (Path(d) / "node_modules" / "gltf-validator").is_dir():
            return Path(d)
    return None


def test_glb_passes_the_khronos_validator(written):
    *_, d, _ = written
    vdir = _validator_dir()
    if vdir is None or shutil.which("node") is None:
        pytest.skip("Khronos' glTF validator is not installed (npm install gltf-validator)")
    js = ("const v=require('gltf-validator');const fs=require('fs');"
          "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[1]))).then(r=>"
          "console.log(JSON.stringify(r.issues))).catch(e=>{console.error(e);process.exit(2)})")
    out = subprocess.run(["node", "-e", js, str(d / "person_3_textured.glb")], cwd=vdir, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    issues = json.loads(out.stdout)
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:5]


def test_png_bytes_round_trip():
    import cv2

    img = (np.arange(48, dtype=np.uint8).reshape(4, 4, 3))
    back = cv2.imdecode(np.frombuffer(png_bytes(img), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert np.array_equal(back, img)
