"""Loading SMPL-family files: .npz and chumpy .pkl agree; bad files get a clear ModelFileError."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from smpl_synth import make_model, write_npz, write_pkl

from smplify.body.smpl_model import load_smpl_family
from smplify.errors import ConfigError, ModelFileError


@pytest.fixture(scope="module")
def arrays():
    return make_model("smpl", 300, num_betas=10, seed=11)


@pytest.mark.parametrize("kind, nv, nb", [("smpl", 300, 10), ("smplh", 600, 16), ("smplx", 700, 20)])
def test_npz_and_chumpy_pkl_give_the_same_model(tmp_path, kind, nv, nb):
    a = make_model(kind, nv, num_betas=nb, seed=12)
    write_npz(tmp_path / "m.npz", a)
    write_pkl(tmp_path / "m.pkl", a)
    m1 = load_smpl_family(tmp_path / "m.npz", kind)
    m2 = load_smpl_family(tmp_path / "m.pkl", kind)
    assert m1.num_joints == {"smpl": 24, "smplh": 52, "smplx": 55}[kind] and m1.num_shape == 10
    rng = np.random.default_rng(0)
    p = m1.zero_params(1)
    p["pose"] = torch.tensor(rng.normal(0, 0.4, p["pose"].shape), dtype=torch.float32)
    o1, o2 = m1(**p, vertices=True, layout="body25"), m2(**p, vertices=True, layout="body25")
    torch.testing.assert_close(o1.vertices, o2.vertices, rtol=0, atol=1e-7)
    torch.testing.assert_close(o1.keypoints, o2.keypoints, rtol=0, atol=1e-7)


def test_posedirs_layouts_and_num_betas(tmp_path, arrays):
    a = dict(arrays)
    ref = load_smpl_family(_npz(tmp_path / "ref.npz", a), "smpl")
    p = ref.zero_params(1)
    p["pose"][:, 3] = torch.tensor([0.5, -0.3, 0.2])
    v, p_num = a["posedirs"].shape[0], a["posedirs"].shape[2]
    for i, pd in enumerate([a["posedirs"].reshape(v * 3, p_num), a["posedirs"].reshape(v * 3, p_num).T,
                            a["posedirs"].transpose(2, 0, 1)]):
        m = load_smpl_family(_npz(tmp_path / f"l{i}.npz", {**a, "posedirs": pd}), "smpl")
        torch.testing.assert_close(m(**p, vertices=True).vertices, ref(**p, vertices=True).vertices)
    assert load_smpl_family(tmp_path / "ref.npz", "smpl", num_betas=4).num_shape == 4
    with pytest.raises(ConfigError, match="num_betas"):
        load_smpl_family(tmp_path / "ref.npz", "smpl", num_betas=11)
    with pytest.raises(ConfigError, match="smplx"):
        load_smpl_family(tmp_path / "ref.npz", "flame")


def test_smplx_identity_part_of_400_components(tmp_path):
    a = make_model("smplx", 700, num_betas=400, seed=13)
    m = load_smpl_family(_npz(tmp_path / "SMPLX_NEUTRAL.npz", a), "smplx", num_betas=300)
    assert m.num_shape == 300
    torch.testing.assert_close(m.shapedirs[299], torch.tensor(a["shapedirs"][:, :, 299], dtype=torch.float32))
    with pytest.raises(ConfigError, match="300 shape"):
        load_smpl_family(tmp_path / "SMPLX_NEUTRAL.npz", "smplx", num_betas=301)


def _npz(path, arrays):
    write_npz(path, arrays)
    return path


def test_missing_file_names_the_file_and_the_fix(tmp_path):
    with pytest.raises(ModelFileError) as err:
        load_smpl_family(tmp_path / "SMPL_NEUTRAL.pkl", "smpl")
    msg = str(err.value)
    assert "SMPL_NEUTRAL.pkl" in msg and "not found" in msg and "smpl.is.tue.mpg.de" in msg
    with pytest.raises(ModelFileError, match="folder"):
        load_smpl_family(tmp_path, "smpl")
    (tmp_path / "model.obj").write_text("v 0 0 0\n")
    with pytest.raises(ModelFileError, match="model.obj.*.pkl or .npz"):
        load_smpl_family(tmp_path / "model.obj", "smpl")


@pytest.mark.parametrize("name, content", [
    ("SMPL_NEUTRAL.pkl", b"\x80\x02}q\x00(X\x01"),  # truncated pickle
    ("SMPL_NEUTRAL.pkl", b"<html>404 Not Found</html>"),  # a saved error page
    ("SMPL_NEUTRAL.npz", b"PK\x03\x04 not really a zip"),
    ("SMPL_NEUTRAL.npz", b""),
])
def test_corrupt_files(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(ModelFileError, match=f"{name}.*(corrupt|truncated)"):
        load_smpl_family(path, "smpl")


def test_truncated_npz(tmp_path, arrays):
    raw = _npz(tmp_path / "full.npz", arrays).read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelFileError, match="cut.npz"):
        load_smpl_family(tmp_path / "cut.npz", "smpl")


def test_wrong_keys(tmp_path, arrays):
    a = {k: v for k, v in arrays.items() if k != "weights"}
    with pytest.raises(ModelFileError, match=r"m.npz.*missing keys \['weights'\]"):
        load_smpl_family(_npz(tmp_path / "m.npz", a), "smpl")
    (tmp_path / "list.pkl").write_bytes(b"\x80\x02]q\x00.")  # a pickled empty list
    with pytest.raises(ModelFileError, match="list.pkl.*dict"):
        load_smpl_family(tmp_path / "list.pkl", "smpl")
    bad = {**arrays, "shapedirs": arrays["shapedirs"][:10]}
    with pytest.raises(ModelFileError, match="shapedirs has shape"):
        load_smpl_family(_npz(tmp_path / "s.npz", bad), "smpl")
    bad = {**arrays, "posedirs": arrays["posedirs"][:, :, :100]}
    with pytest.raises(ModelFileError, match="posedirs has shape"):
        load_smpl_family(_npz(tmp_path / "p.npz", bad), "smpl")
    bad = {**arrays, "f": np.array([[0, 1, 99999]])}
    with pytest.raises(ModelFileError, match="f indexes"):
        load_smpl_family(_npz(tmp_path / "f.npz", bad), "smpl")


def test_object_arrays_refused_in_npz(tmp_path, arrays):
    path = tmp_path / "obj.npz"
    np.savez(path, **{**arrays, "f": np.array([{"x": 1}], dtype=object)})  # needs pickle to read
    with pytest.raises(ModelFileError, match="obj.npz.*'f'"):
        load_smpl_family(path, "smpl")


def test_wrong_kind_says_which_to_use(tmp_path, arrays):
    path = _npz(tmp_path / "SMPL_NEUTRAL.npz", arrays)
    with pytest.raises(ModelFileError) as err:
        load_smpl_family(path, "smplx")
    msg = str(err.value)
    assert "SMPL_NEUTRAL.npz" in msg and "holds a SMPL model (24 joints" in msg
    assert f"--model smpl:{path}" in msg
    x = _npz(tmp_path / "SMPLX_NEUTRAL.npz", make_model("smplx", 700, num_betas=20))
    with pytest.raises(ModelFileError, match=f"SMPL-X model .*--model smplx:{x}"):
        load_smpl_family(x, "smpl")
    h = _npz(tmp_path / "SMPLH.npz", make_model("smplh", 600))
    with pytest.raises(ModelFileError, match="--model smplh:"):
        load_smpl_family(h, "smpl-x")


def test_bad_values(tmp_path, arrays):
    nan = {**arrays, "v_template": arrays["v_template"].copy()}
    nan["v_template"][5, 1] = np.nan
    with pytest.raises(ModelFileError, match="NaN"):
        load_smpl_family(_npz(tmp_path / "nan.npz", nan), "smpl")
    mm = {**arrays, "v_template": arrays["v_template"] * 1000}
    with pytest.raises(ModelFileError, match="metres"):
        load_smpl_family(_npz(tmp_path / "mm.npz", mm), "smpl")
    mirrored = {**arrays, "v_template": arrays["v_template"] * np.array([-1.0, 1.0, 1.0])}
    with pytest.raises(ModelFileError, match="frame"):
        load_smpl_family(_npz(tmp_path / "mirror.npz", mirrored), "smpl")


def test_unofficial_tree_warns(tmp_path, arrays):
    kt = arrays["kintree_table"].copy()
    kt[0, 22] = 18  # left_hand hangs from the elbow instead of the wrist
    with pytest.warns(UserWarning, match="kinematic tree differs"):
        m = load_smpl_family(_npz(tmp_path / "tree.npz", {**arrays, "kintree_table": kt}), "smpl")
    assert m.parents[22] == 18
    kt[0, 5] = 9  # a parent after its child
    with pytest.raises(ModelFileError, match="parent after its child"):
        load_smpl_family(_npz(tmp_path / "tree2.npz", {**arrays, "kintree_table": kt}), "smpl")
