"""Filling unseen vertices: harmonic interpolation over the mesh from the seen ones.

Each unseen vertex takes the average of its neighbours (the graph Laplacian's solution with the
seen vertices held fixed), so colours spread smoothly from the seen surface round to the back.
A small pull towards the mean of the seen values keeps the solve well posed on pieces of the
mesh that no seen vertex touches.
"""

from __future__ import annotations

import hashlib

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

__all__ = ["harmonic_fill"]

_PULL = 1e-4
_LAPLACIANS: dict[tuple[str, int], sp.csr_matrix] = {}


def _laplacian(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """The mesh graph's Laplacian ``D - A`` (an edge shared by two faces counts once), cached per mesh."""
    f = np.ascontiguousarray(faces, np.int64)
    key = (hashlib.sha1(f.tobytes()).hexdigest(), n)
    lap = _LAPLACIANS.get(key)
    if lap is None:
        i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
        j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
        a = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
        a.data[:] = 1.0
        lap = _LAPLACIANS[key] = (sp.diags(np.asarray(a.sum(1)).ravel()) - a).tocsr()
    return lap


def harmonic_fill(faces: np.ndarray, values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Values at every vertex: ``values`` where ``known``, the harmonic fill elsewhere.

    Args:
        faces: ``(F, 3)`` triangles.
        values: ``(V, C)`` per-vertex values (only the known rows are read).
        known: ``(V,)`` bool.
    Returns:
        ``(V, C)`` float64. With no known vertex at all, zeros.
    """
    v = np.asarray(values, np.float64)
    known = np.asarray(known, bool)
    out = np.zeros_like(v)
    if not known.any():
        return out
    out[known] = v[known]
    unk = np.flatnonzero(~known)
    if len(unk) == 0:
        return out
    lap = _laplacian(faces, len(v))
    luu = lap[unk][:, unk] + _PULL * sp.identity(len(unk))
    rhs = -(lap[unk][:, np.flatnonzero(known)] @ v[known]) + _PULL * v[known].mean(0)
    out[unk] = np.asarray(spsolve(luu.tocsc(), rhs)).reshape(len(unk), -1)
    return out

