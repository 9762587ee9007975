"""Read and check the arrays of an official SMPL / SMPL+H / SMPL-X model file (.pkl or .npz).

Keys used (official names): ``v_template (V, 3)``, ``shapedirs (V, 3, S)`` (SMPL-X: identity then
expression components), ``posedirs (V, 3, 9 (J - 1))`` (also accepted: ``(V*3, P)``,
``(P, V*3)``, ``(P, V, 3)``), ``J_regressor (J, V)`` (SciPy sparse in the pickles, dense in the
.npz), ``weights (V, J)``, ``kintree_table (2, J)`` (row 0: parents, the root's is -1 or
2**32-1; row 1: joint ids), ``f (F, 3)``. Other keys (hand PCA, landmarks, priors) are ignored.
Every problem raises :class:`~smplify.errors.ModelFileError` naming the file and the fix.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from smplify.body.smpl_pickle import load_restricted_pickle, to_array
from smplify.body.smpl_topology import JOINT_COUNT, OFFICIAL_VERTEX_COUNT
from smplify.errors import ModelFileError

__all__ = ["read_smpl_arrays", "REQUIRED_KEYS"]

REQUIRED_KEYS = ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f")
_KIND_NAME = {"smpl": "SMPL", "smplh": "SMPL+H", "smplx": "SMPL-X"}


def _open(path: Path) -> Any:
    """A mapping ``key -> value`` (lazy for .npz); raises ModelFileError."""
    if not path.exists():
        raise ModelFileError(
            f"{path}: model file not found. SMPL-family files are not shipped: download them "
            "from smpl.is.tue.mpg.de / mano.is.tue.mpg.de / smpl-x.is.tue.mpg.de (free "
            "registration, their licence) and pass e.g. --model smpl:/path/SMPL_NEUTRAL.pkl")
    if path.is_dir():
        raise ModelFileError(f"{path}: is a folder; pass the model file itself, e.g. {path}/SMPL_NEUTRAL.pkl")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise ModelFileError(f"{path}: not a readable .npz archive ({exc}); the file is "
                                 "corrupt or truncated: download it again") from None
    if suffix in (".pkl", ".pickle"):
        data = load_restricted_pickle(path)
        if not isinstance(data, dict):
            raise ModelFileError(f"{path}: holds a {type(data).__name__}, not the dict of arrays of "
                                 "an SMPL-family model file")
        return data
    raise ModelFileError(f"{path}: unsupported model file type {suffix or '(none)'!r}; "
                         "pass the official .pkl or .npz file")


def _get(data: Any, key: str, path: Path) -> np.ndarray:
    try:
        value = data[key]
        arr = to_array(value) if not isinstance(value, np.ndarray) else value
        if arr.dtype == object:
            raise ValueError("object array")
    except KeyError:
        raise ModelFileError(f"{path}: key {key!r} is missing") from None
    except (ValueError, TypeError, OSError, zipfile.BadZipFile) as exc:
        raise ModelFileError(f"{path}: key {key!r} is not a numeric array ({exc}); the file is "
                             "corrupt or not an official model file") from None
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ModelFileError(f"{path}: key {key!r} has dtype {arr.dtype}, expected numbers")
    return arr


def _guess(num_joints: int, num_verts: int) -> str:
    for kind, nj in JOINT_COUNT.items():
        if nj == num_joints:
            return kind
    if num_joints == 16 and num_verts == 778:
        return "mano"
    return "unknown"


def _want(cond: bool, path: Path, what: str) -> None:
    if not cond:
        raise ModelFileError(f"{path}: {what}; the file is corrupt or not an official model file")


def read_smpl_arrays(path: str | Path, kind: str) -> dict[str, np.ndarray]:
    """Load and check the model arrays of ``path``, which must hold a ``kind`` model.

    Args:
        path: ``.pkl`` (restricted unpickler, no chumpy) or ``.npz`` (``allow_pickle=False``).
        kind: ``"smpl"``, ``"smplh"`` or ``"smplx"``.

    Returns:
        a dict of float64 ``v_template (V, 3)``, ``shapedirs (V, 3, S)``, ``posedirs (V, 3, 9 (J-1))``,
        ``J_regressor (J, V)`` (dense), ``weights (V, J)``; int64 ``parents (J,)``, ``f (F, 3)``.
    """
    path = Path(path)
    data = _open(path)
    try:
        keys = set(data.files if hasattr(data, "files") else data.keys())
        missing = [k for k in REQUIRED_KEYS if k not in keys]
        if missing:
            raise ModelFileError(
                f"{path}: missing keys {missing} (found {sorted(map(str, keys))[:12]}); this is not "
                f"an official {_KIND_NAME[kind]} model file: use the .pkl or .npz from the official site")
        raw = {k: _get(data, k, path) for k in REQUIRED_KEYS}
    finally:
        if hasattr(data, "close"):
            data.close()

    vt = np.asarray(raw["v_template"], dtype=np.float64)
    _want(vt.ndim == 2 and vt.shape[1] == 3 and vt.shape[0] > 0, path,
          f"v_template has shape {vt.shape}, expected (V, 3)")
    nv = vt.shape[0]
    w = np.asarray(raw["weights"], dtype=np.float64)
    _want(w.ndim == 2 and w.shape[0] == nv, path, f"weights has shape {w.shape}, expected ({nv}, J)")
    nj = w.shape[1]
    found = _guess(nj, nv)
    if found != kind:
        hint = (f"pass --model {found}:{path}" if found in JOINT_COUNT else
                "MANO hand models are not body models" if found == "mano" else
                f"{kind} has {JOINT_COUNT[kind]} joints")
        raise ModelFileError(
            f"{path}: holds a {_KIND_NAME.get(found, found)} model ({nj} joints, {nv} vertices), "
            f"not {_KIND_NAME[kind]} ({JOINT_COUNT[kind]} joints, {OFFICIAL_VERTEX_COUNT[kind]} "
            f"vertices); {hint}")

    kt = raw["kintree_table"]
    _want(kt.ndim == 2 and kt.shape == (2, nj), path, f"kintree_table has shape {kt.shape}, expected (2, {nj})")
    _want(np.array_equal(kt[1].astype(np.int64), np.arange(nj)), path, "kintree_table row 1 is not 0..J-1")
    parents = kt[0].astype(np.int64)
    parents[0] = -1
    _want(bool(np.all((parents[1:] >= 0) & (parents[1:] < np.arange(1, nj)))), path,
          "kintree_table has a parent after its child")

    jr = np.asarray(raw["J_regressor"], dtype=np.float64)
    _want(jr.shape == (nj, nv), path, f"J_regressor has shape {jr.shape}, expected ({nj}, {nv})")
    sd = np.asarray(raw["shapedirs"], dtype=np.float64)
    if sd.ndim == 2 and sd.shape[0] == nv * 3:
        sd = sd.reshape(nv, 3, -1)
    _want(sd.ndim == 3 and sd.shape[:2] == (nv, 3) and sd.shape[2] > 0, path,
          f"shapedirs has shape {sd.shape}, expected ({nv}, 3, S)")
    pd = _posedirs(np.asarray(raw["posedirs"], dtype=np.float64), nv, 9 * (nj - 1), path)
    f = raw["f"]
    _want(np.issubdtype(f.dtype, np.integer) and f.ndim == 2 and f.shape[1] == 3, path,
          f"f has shape {f.shape} and dtype {f.dtype}, expected integer (F, 3)")
    f = f.astype(np.int64)
    _want(f.size == 0 or (f.min() >= 0 and f.max() < nv), path, "f indexes vertices that do not exist")
    for name, arr in (("v_template", vt), ("shapedirs", sd), ("posedirs", pd), ("J_regressor", jr),
                      ("weights", w)):
        _want(bool(np.isfinite(arr).all()), path, f"{name} holds NaN or infinite values")

    _check_frame(path, vt, jr @ vt)
    return {"v_template": vt, "shapedirs": sd, "posedirs": pd, "J_regressor": jr, "weights": w,
            "parents": parents, "f": f}


def _posedirs(pd: np.ndarray, nv: int, num_p: int, path: Path) -> np.ndarray:
    """Any of the layouts seen in the wild, as ``(V, 3, P)``."""
    if pd.ndim == 3 and pd.shape == (nv, 3, num_p):
        return pd
    if pd.ndim == 3 and pd.shape == (num_p, nv, 3):
        return pd.transpose(1, 2, 0)
    if pd.ndim == 2 and pd.shape == (nv * 3, num_p):
        return pd.reshape(nv, 3, num_p)
    if pd.ndim == 2 and pd.shape == (num_p, nv * 3):
        return pd.T.reshape(nv, 3, num_p)
    raise ModelFileError(f"{path}: posedirs has shape {pd.shape}, expected ({nv}, 3, {num_p}); "
                         "the file is corrupt or not an official model file")


def _check_frame(path: Path, vt: np.ndarray, joints: np.ndarray) -> None:
    """The template must be in SMPL's frame and in metres: y up, +x the body's left."""
    height = float(vt[:, 1].max() - vt[:, 1].min())
    if not 0.3 < height < 3.0:
        raise ModelFileError(f"{path}: template is {height:.3g} units tall; SMPL-family files are "
                             "in metres (about 1.0-2.2 m): the file is not an official model")
    # joints 1/2 are left/right hip, 15 the head, in every SMPL-family file.
    if not (joints[1, 0] > joints[2, 0] and joints[15, 1] > joints[0, 1]):
        raise ModelFileError(f"{path}: rest joints are not in SMPL's frame (+y up, +x the body's "
                             "left); the file is not an official SMPL-family model")
