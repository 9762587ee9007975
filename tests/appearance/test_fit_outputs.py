"""`--texture` / `--vertex-colors` through the output writer: the files appear beside the others,
and a body model without texture coordinates fails in one clear line after everything else."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from smplify.appearance.options import AppearanceOptions
from smplify.errors import ConfigError, ModelFileError
from smplify.io.options import OutputOptions, add_output_arguments
from smplify.io.outputs import write_fit_outputs
from appearance_synth import anny

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "io"))
from fake_fit import BlobBody, blob_result  # noqa: E402

BOTH = AppearanceOptions(texture=True, vertex_colors=True, texture_size=128)


def image(cam):
    rng = np.random.default_rng(1)
    return rng.integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8)


def test_flags_map_onto_typed_options():
    import argparse

    p = argparse.ArgumentParser()
    add_output_arguments(p)
    o = OutputOptions.from_args(p.parse_args(["--texture", "--texture-size", "512"]))
    assert o.appearance == AppearanceOptions(texture=True, vertex_colors=False, texture_size=512)
    assert OutputOptions.from_args(p.parse_args([])).appearance == AppearanceOptions()
    assert not AppearanceOptions().wanted  # off by default (docs/tuning.md, Appearance)
    with pytest.raises(ConfigError, match="texture size"):
        OutputOptions.from_args(p.parse_args(["--texture-size", "5"]))


def test_appearance_files_beside_the_others(tmp_path):
    body = anny()
    res = blob_result(body, n_people=2)
    paths = write_fit_outputs(res, image(res.camera), tmp_path, body=body,
                              options=OutputOptions(renderer="software", views=("overlay", "side"), appearance=BOTH))
    for i in (0, 1):
        for name in ("textured.glb", "textured.obj", "textured.mtl", "textured.png", "colors.ply"):
            assert f"person_{i}_{name}" in paths and (tmp_path / f"person_{i}_{name}").stat().st_size > 0
    assert {"overlay_textured.png", "side_textured.png", "overlay.png", "result.json"} <= set(paths)
    none = write_fit_outputs(res, image(res.camera), tmp_path / "plain", body=body,
                             options=OutputOptions(renderer="software", views=()))
    assert not [n for n in none if "textured" in n or "colors" in n]


def test_a_model_without_uvs_keeps_the_other_files(tmp_path):
    body = BlobBody()
    res = blob_result(body, n_people=1)
    opts = OutputOptions(renderer="software", views=("overlay",), appearance=BOTH)
    with pytest.raises(ModelFileError, match="no texture coordinates") as e:
        write_fit_outputs(res, image(res.camera), tmp_path, body=body, options=opts)
    assert {"result.json", "overlay.png", "person_0.obj"} <= set(e.value.paths)
    with pytest.raises(ConfigError, match="from the image"):
        write_fit_outputs(res, None, tmp_path / "noimg", body=body, options=opts)


def test_a_persons_mask_limits_the_sampling(tmp_path):
    """With ``--mask`` the people carry masks; appearance samples only inside them (here person 0's
    mask is empty, so nothing of person 0 is sampled: its colours are all filled, i.e. uniform)."""
    import dataclasses

    import trimesh

    from smplify.keypoints.person_mask import PersonMask

    body = anny()
    res = blob_result(body, n_people=2)
    empty = PersonMask(np.zeros((1, 1), np.float32), (0, 0), (res.camera.height, res.camera.width), "user")
    p0 = dataclasses.replace(res.people[0], keypoints2d=res.people[0].keypoints2d.with_mask(empty))
    res = dataclasses.replace(res, people=(p0,) + tuple(res.people[1:]))
    write_fit_outputs(res, image(res.camera), tmp_path, body=body, options=OutputOptions(
        renderer="software", views=(), mesh_formats=(), appearance=AppearanceOptions(vertex_colors=True)))
    c0 = np.asarray(trimesh.load(tmp_path / "person_0_colors.ply", process=False).visual.vertex_colors)[:, :3]
    c1 = np.asarray(trimesh.load(tmp_path / "person_1_colors.ply", process=False).visual.vertex_colors)[:, :3]
    assert (c0 == 0).all()                       # no seen vertex: nothing to fill from
    assert c1.std(0).mean() > 20                 # the random image's colours
