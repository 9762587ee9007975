"""anny's texture coordinates (MakeHuman's, CC0), kept beside our anny cache.

anny loads the MakeHuman base mesh with one texture coordinate per face corner
(``texture_coordinates (T0, 2)``, ``face_texture_coordinate_indices (F, 3)``, OBJ convention:
``v`` up). Its ``anny`` topology is already triangles, in the order of the faces our cache keeps,
which :func:`build_anny_uv` checks face by face before using them. The first use imports anny
(about 2 s) and writes ``$SMPLIFY_CACHE_DIR/anny_uv_v1.npz`` (about 0.3 MB); later uses read that.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np

from smplify.appearance.uv_layout import UVLayout, faces_digest
from smplify.body.anny_cache import LOCAL_CHANGES, RIG, TOPOLOGY, cache_dir
from smplify.errors import ModelFileError

__all__ = ["anny_uv_layout", "build_anny_uv", "uv_cache_path"]

_VERSION = 1
_LOCK = threading.Lock()
_LOADED: dict[str, UVLayout] = {}


def uv_cache_path() -> Path:
    return cache_dir() / f"anny_uv_v{_VERSION}.npz"


def build_anny_uv(faces: np.ndarray) -> UVLayout:
    """Texture coordinates from the anny package, checked against ``faces`` (the body's ``(F, 3)``).

    Raises:
        ModelFileError: anny is missing, has no texture coordinates, or its faces are not ours.
    """
    try:
        import anny

        model = anny.Anny(rig=RIG, topology=TOPOLOGY, skinning_method="lbs",
                          local_changes=list(LOCAL_CHANGES.values()))
    except Exception as e:  # noqa: BLE001 - whatever anny raises, the message says what to do
        raise ModelFileError(f"anny could not be loaded for its texture coordinates ({e}); "
                             "reinstall anny (pip install anny) and run `smplify cache build`") from e
    tc, ftc = model.texture_coordinates, model.face_texture_coordinate_indices
    if tc is None or ftc is None:
        raise ModelFileError("this anny has no texture coordinates for its mesh; install anny >= 0.6.2")
    mf = model.faces.detach().cpu().numpy().astype(np.int64)
    f = np.asarray(faces, np.int64)
    if mf.shape != f.shape or not np.array_equal(mf, f):
        raise ModelFileError(f"anny's mesh ({mf.shape[0]} faces) is not the one in our anny cache "
                             f"({f.shape[0]} faces); rebuild the cache: `smplify cache build`")
    used, corner = np.unique(ftc.detach().cpu().numpy().reshape(-1), return_inverse=True)
    uv = tc.detach().cpu().numpy()[used].astype(np.float64)
    uv[:, 1] = 1.0 - uv[:, 1]  # OBJ's v up -> glTF's v down
    return UVLayout(uv.astype(np.float32), corner.reshape(f.shape), f, source="anny (MakeHuman UVs)")


def _write(path: Path, layout: UVLayout, digest: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
    np.savez_compressed(tmp, uv=layout.uv, face_uv=layout.face_uv.astype(np.int32), digest=np.array(digest))
    os.replace(tmp, path)


def anny_uv_layout(faces: np.ndarray) -> UVLayout:
    """The anny layout for the body's ``faces`` (``(F, 3)``), from the cache file or built once."""
    digest = faces_digest(faces)
    with _LOCK:
        if digest in _LOADED:
            return _LOADED[digest]
        path = uv_cache_path()
        layout = None
        if path.exists():
            try:
                with np.load(path) as d:
                    if str(d["digest"]) == digest:
                        layout = UVLayout(d["uv"], d["face_uv"], faces, source="anny (MakeHuman UVs)")
            except (OSError, ValueError, KeyError):
                layout = None  # a damaged cache is rebuilt below
        if layout is None:
            layout = build_anny_uv(faces)
            try:
                _write(path, layout, digest)
            except OSError:
                pass  # a read-only cache folder only costs the rebuild next time
        _LOADED[digest] = layout
        return layout
