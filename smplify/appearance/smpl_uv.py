"""Texture coordinates of an SMPL-family model file, where the file carries them.

Some model files hold ``vt (T, 2)`` (OBJ convention, ``v`` up) and ``ft (F, 3)`` (each face
corner's coordinate) beside the official keys; the ones that do not give a clear error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smplify.appearance.uv_layout import UVLayout
from smplify.body.smpl_pickle import load_restricted_pickle, to_array
from smplify.errors import ModelFileError

__all__ = ["smpl_uv_layout"]


def _read(path: Path) -> tuple[np.ndarray | None, np.ndarray | None]:
    if path.suffix.lower() == ".npz":
        with np.load(path, allow_pickle=False) as d:
            return (d["vt"] if "vt" in d else None), (d["ft"] if "ft" in d else None)
    data = load_restricted_pickle(path)
    get = lambda k: to_array(data[k]) if isinstance(data, dict) and k in data else None  # noqa: E731
    return get("vt"), get("ft")


def smpl_uv_layout(path: str | Path, faces: np.ndarray) -> UVLayout:
    """The layout stored in the model file ``path``, for the body's ``faces`` ``(F, 3)``.

    Raises:
        ModelFileError: the file has no ``vt`` / ``ft``, or they do not fit ``faces``.
    """
    path = Path(path)
    try:
        vt, ft = _read(path)
    except (OSError, ValueError) as e:
        raise ModelFileError(f"{path}: cannot read its texture coordinates ({e})") from e
    if vt is None or ft is None:
        raise ModelFileError(f"{path}: this model file has no texture coordinates (keys vt and ft), so "
                             "no texture map can be made; use vertex colours instead, or a model file with UVs")
    f = np.asarray(faces, np.int64)
    vt = np.asarray(vt, np.float64).reshape(-1, 2)
    ft = np.asarray(ft, np.int64)
    if ft.shape != f.shape or ft.min() < 0 or ft.max() >= len(vt):
        raise ModelFileError(f"{path}: its texture faces ft {ft.shape} do not match its faces {f.shape}")
    uv = np.stack([vt[:, 0], 1.0 - vt[:, 1]], 1).astype(np.float32)
    return UVLayout(uv, ft, f, source=str(path))
