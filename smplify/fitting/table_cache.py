"""Tables derived from a body model's mesh, kept on disk between processes.

A scan registration needs the two-ring candidate table of the body's rest mesh
(:func:`~smplify.fitting.proximity.ring_triangles`): about 0.25 s of CPU a process for anny's
13,718 vertices, the same every time. It is stored in the smplify cache folder
(:func:`smplify.body.anny_cache.cache_dir`) under a digest of everything it is computed from
(the mesh's vertices and faces, the arguments), so another mesh or model gets its own file and a
stale one is never read. An unreadable file, or a cache folder that cannot be written, only
costs the computation.
"""

from __future__ import annotations

import hashlib
from typing import Callable

import numpy as np

__all__ = ["cached_table"]


def _digest(name: str, arrays: tuple[np.ndarray, ...], extra: tuple) -> str:
    h = hashlib.sha256(f"{name}|{extra!r}".encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:24]


def cached_table(name: str, arrays: tuple[np.ndarray, ...], extra: tuple,
                 compute: Callable[[], np.ndarray]) -> np.ndarray:
    """``compute()``, or the array a process stored for the same ``name``, ``arrays`` (its
    inputs) and ``extra`` (its other arguments; ``repr``-able)."""
    from smplify.body.anny_cache import cache_dir

    path = cache_dir() / "tables" / f"{name}-{_digest(name, arrays, extra)}.npy"
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        pass
    out = compute()
    try:
        import os
        import tempfile

        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                np.save(f, out, allow_pickle=False)
            os.replace(tmp, path)   # atomic: racing processes write the same bytes
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError:
        pass
    return out
