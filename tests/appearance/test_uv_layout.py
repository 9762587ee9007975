"""Texture layouts: anny's MakeHuman UVs mapped onto our mesh (seams, orientation), the texel map,
and the UVs of SMPL-family files where they carry them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from smplify.appearance.body_uv import body_uv_layout
from smplify.appearance.smpl_uv import smpl_uv_layout
from smplify.appearance.texel_map import texel_map
from smplify.errors import ModelFileError
from appearance_synth import anny

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "body"))
from smpl_synth import make_model, write_npz  # noqa: E402


@pytest.fixture(scope="module")
def body():
    return anny()


def test_anny_layout_covers_every_face_and_splits_seams(body):
    lay = body_uv_layout(body)
    faces = body.faces.numpy()
    assert lay.face_uv.shape == faces.shape and np.array_equal(lay.faces, faces)
    assert lay.uv.min() >= 0.0 and lay.uv.max() <= 1.0
    s = lay.split()
    assert np.array_equal(s.vertex[s.faces], faces)          # same triangles, same order
    assert np.allclose(s.uv[s.faces], lay.corner_uv())        # each corner keeps its coordinate
    assert body.num_vertices < len(s.vertex) < 1.3 * body.num_vertices  # seams doubled, nothing else
    assert len(np.unique(s.vertex)) == body.num_vertices


def test_anny_layout_is_upright_in_gltf_convention(body):
    """MakeHuman's atlas has the body upright with the feet along the bottom edge: in glTF
    coordinates (v down) the feet have large v and the shoulders small v."""
    lay = body_uv_layout(body)
    parts = list(body.part_names)
    vp = body.vertex_part.numpy()
    s = lay.split()
    v_of = lambda names: s.uv[np.isin(vp[s.vertex], [parts.index(n) for n in names]), 1].mean()  # noqa: E731
    assert v_of(["left_foot", "right_foot"]) > 0.8
    assert v_of(["chest", "left_shoulder", "right_shoulder"]) < 0.4


def test_uv_triangles_keep_the_orientation_of_the_surface(body):
    """Within the atlas, nearly every triangle keeps one winding (a flipped v or mismatched
    corners would scramble it)."""
    c = body_uv_layout(body).corner_uv().astype(np.float64)
    area = (c[:, 1, 0] - c[:, 0, 0]) * (c[:, 2, 1] - c[:, 0, 1]) - (c[:, 2, 0] - c[:, 0, 0]) * (c[:, 1, 1] - c[:, 0, 1])
    major = max((area > 0).mean(), (area < 0).mean())
    assert major > 0.99


def test_texel_map_points_at_the_texel_centres(body):
    lay = body_uv_layout(body)
    tm = texel_map(lay, 256)
    uv = np.einsum("nk,nkc->nc", tm.bary.astype(np.float64), lay.corner_uv()[tm.face].astype(np.float64))
    centre = np.stack([(tm.cols + 0.5) / 256, (tm.rows + 0.5) / 256], 1)
    assert np.abs(uv - centre).max() < 1e-4
    assert 0.5 < len(tm.face) / 256 ** 2 < 0.75
    img = np.zeros((256, 256, 3), np.uint8)
    img.reshape(-1, 3)[tm.flat] = 200
    tm.fill_gutter(img)
    assert (img.reshape(-1, 3)[tm.gutter_dst] == 200).all() and len(tm.gutter_dst) > 0


def test_smpl_file_uvs_and_a_clear_error_without_them(tmp_path):
    arr = make_model("smpl", num_verts=300)
    f = arr["f"].astype(np.int64)
    write_npz(tmp_path / "plain.npz", arr)
    with pytest.raises(ModelFileError, match="no texture coordinates"):
        smpl_uv_layout(tmp_path / "plain.npz", f)
    rng = np.random.default_rng(0)
    vt = rng.random((len(f) * 3, 2))
    ft = np.arange(len(f) * 3).reshape(-1, 3)
    write_npz(tmp_path / "uv.npz", {**arr, "vt": vt, "ft": ft})
    lay = smpl_uv_layout(tmp_path / "uv.npz", f)
    assert np.allclose(lay.uv[:, 1], 1.0 - vt[:, 1]) and np.array_equal(lay.face_uv, ft)
    with pytest.raises(ModelFileError, match="do not match"):
        smpl_uv_layout(tmp_path / "uv.npz", f[:-1])
