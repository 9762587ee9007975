"""The restricted unpickler: official-style chumpy pickles load without chumpy; code never runs."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from smpl_synth import fake_chumpy, make_model, pickle_bytes

from smplify.body.smpl_pickle import ChumpyStub, SparseStub, load_restricted_pickle, to_array
from smplify.errors import ModelFileError


@pytest.fixture(scope="module")
def arrays():
    return make_model("smpl", 200, num_betas=4)


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
def test_chumpy_pickle_loads_without_chumpy(tmp_path, arrays, protocol):
    path = tmp_path / "SMPL_NEUTRAL.pkl"
    path.write_bytes(pickle_bytes(arrays, protocol))
    assert "chumpy" not in sys.modules and "chumpy.ch" not in sys.modules
    data = load_restricted_pickle(path)
    assert "chumpy" not in sys.modules  # the stub is ours; nothing was imported
    ch = data["v_template"]
    assert isinstance(ch, ChumpyStub) and ch.chumpy_class == "chumpy.ch.Ch"
    np.testing.assert_array_equal(ch.r, arrays["v_template"])
    np.testing.assert_array_equal(ch.x, arrays["v_template"])
    np.testing.assert_array_equal(to_array(data["shapedirs"]), arrays["shapedirs"])
    assert isinstance(data["J_regressor"], SparseStub)
    np.testing.assert_array_equal(to_array(data["J_regressor"]), arrays["J_regressor"])
    np.testing.assert_array_equal(data["kintree_table"], arrays["kintree_table"])
    assert data["bs_type"] == "lrotmin"


def test_python2_module_names_are_what_the_file_says(arrays):
    raw = pickle_bytes(arrays, 2)
    assert b"numpy.core.multiarray\n_reconstruct" in raw and b"scipy.sparse.csc\ncsc_matrix" in raw
    assert b"chumpy.ch\nCh" in raw and b"numpy._core" not in raw


@pytest.mark.parametrize("fmt", ["csr", "coo"])
def test_other_sparse_formats(tmp_path, fmt):
    dense = np.array([[0.0, 1.5, 0.0], [2.0, 0.0, 0.5]])
    path = tmp_path / "m.pkl"
    path.write_bytes(pickle.dumps({"J_regressor": getattr(sp, f"{fmt}_matrix")(dense)}, protocol=2))
    np.testing.assert_array_equal(to_array(load_restricted_pickle(path)["J_regressor"]), dense)


class _System:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _Popen:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (subprocess.Popen, (["touch", str(self.marker)],))


class _Eval:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (eval, (f"open({str(self.marker)!r}, 'w')",))


@pytest.mark.parametrize("evil_cls, global_name", [(_System, ".system'"), (_Popen, ".Popen'"),
                                                   (_Eval, ".eval'")])
@pytest.mark.parametrize("protocol", [2, 4])
def test_malicious_pickle_is_refused_without_running(tmp_path, evil_cls, global_name, protocol):
    marker = tmp_path / "pwned"
    path = tmp_path / "SMPL_NEUTRAL.pkl"
    # the payload hides inside an otherwise plausible model dict, after real arrays
    payload = {"v_template": np.zeros((3, 3)), "f": np.zeros((1, 3), np.uint32), "J": evil_cls(marker)}
    path.write_bytes(pickle.dumps(payload, protocol=protocol))
    with pytest.raises(ModelFileError) as err:
        load_restricted_pickle(path)
    assert not marker.exists()
    msg = str(err.value)
    assert str(path) in msg and global_name in msg and "refused" in msg


def test_chumpy_stub_state_never_runs_code(tmp_path):
    """A chumpy object whose state smuggles a payload still reaches the refused global."""
    marker = tmp_path / "pwned"
    with fake_chumpy() as ch:
        raw = pickle.dumps({"v_template": ch(_System(marker))}, protocol=2)
    path = tmp_path / "m.pkl"
    path.write_bytes(raw)
    with pytest.raises(ModelFileError, match="refused"):
        load_restricted_pickle(path)
    assert not marker.exists()


@pytest.mark.parametrize("module, name", [("numpy", "load"), ("builtins", "getattr"),
                                          ("numpy.testing._private.utils", "runstring"),
                                          ("scipy.sparse", "load_npz"), ("copyreg", "__newobj__")])
def test_unlisted_globals_refused(tmp_path, module, name):
    path = tmp_path / "m.pkl"
    path.write_bytes(f"c{module}\n{name}\n.".encode())  # GLOBAL opcode then STOP
    with pytest.raises(ModelFileError, match=f"{module}.{name}"):
        load_restricted_pickle(path)


def test_reconstructor_only_builds_stubs(tmp_path):
    path = tmp_path / "m.pkl"
    # copy_reg._reconstructor(set, object, None): allowed names, disallowed combination
    path.write_bytes(b"ccopy_reg\n_reconstructor\n(c__builtin__\nset\nc__builtin__\nobject\nNtR.")
    with pytest.raises(ModelFileError, match="not a readable model pickle"):
        load_restricted_pickle(path)


def test_corrupt_and_truncated_pickles(tmp_path, arrays):
    bad = tmp_path / "garbage.pkl"
    bad.write_bytes(b"\x00\x01this is not a pickle")
    with pytest.raises(ModelFileError, match="garbage.pkl.*corrupt"):
        load_restricted_pickle(bad)
    cut = tmp_path / "cut.pkl"
    cut.write_bytes(pickle_bytes(arrays, 2)[:5000])
    with pytest.raises(ModelFileError, match="cut.pkl.*(corrupt|truncated)"):
        load_restricted_pickle(cut)
    with pytest.raises(ModelFileError, match="missing.pkl"):
        load_restricted_pickle(tmp_path / "missing.pkl")
