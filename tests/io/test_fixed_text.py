"""OBJ numbers formatted by numpy: the same numbers as Python's ``%.Nf``, and npz files written
at zlib level 1 that numpy reads back exactly."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from smplify.io.fixed_text import fixed_lines
from smplify.util.atomic import atomic_save_npz

EDGES = [[0.0, -0.0, -1e-12], [123.456, -99.999999996, 0.5e-8], [-5e-9, 1.0, 1e-9], [-7.5, -12.25, 3.0],
         [9999.9, -1234.5, -0.75], [0.125, -0.375, 2.5]]


@pytest.mark.parametrize("decimals", [8, 6, 3, 1])
def test_fixed_lines_equal_percent_format(decimals):
    rng = np.random.default_rng(0)
    v = np.concatenate([rng.normal(0, 1.5, (500, 3)), EDGES]).astype(np.float32).astype(np.float64)
    got = fixed_lines("v", v, decimals).decode().splitlines()
    want = ((f"v %.{decimals}f %.{decimals}f %.{decimals}f\n") * len(v) % tuple(v.ravel().tolist())).splitlines()
    assert [g.split() for g in got] == [w.split() for w in want]  # the same tokens, padding aside
    assert all(g.startswith("v ") for g in got)


def test_fixed_lines_large_and_empty():
    assert fixed_lines("v", np.array([[1e5, -1.0, 2.0]]), 3) == b"v 100000.000 -1.000 2.000\n"
    assert fixed_lines("vn", np.zeros((0, 3)), 6) == b""


def test_npz_level_one_reads_back(tmp_path):
    arrays = {"vertices": np.random.default_rng(1).normal(size=(100, 3)).astype(np.float32),
              "names": np.array(["a", "bb"]), "n": np.int32(3)}
    atomic_save_npz(tmp_path / "r.npz", arrays)
    back = np.load(tmp_path / "r.npz")
    assert sorted(back.files) == sorted(arrays)
    assert all(np.array_equal(back[k], v) and back[k].dtype == np.asarray(v).dtype for k, v in arrays.items())
    with zipfile.ZipFile(tmp_path / "r.npz") as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
