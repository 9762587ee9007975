"""`TexelMap`: which face, and where in it, each texel of a texture of a given size shows.

Built once per layout and size (then kept in the cache folder) by rasterising the layout's triangles in texture space with the
software renderer's rasteriser (texel centres inside a triangle), plus a gutter: the uncovered
texels within :data:`GUTTER` texels of a covered one copy their nearest covered texel, so
bilinear filtering and mipmaps at island edges never blend in the empty background.
"""

from __future__ import annotations

import dataclasses
import os
import threading
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy import ndimage

from smplify.appearance.uv_layout import UVLayout
from smplify.body.anny_cache import cache_dir
from smplify.errors import ConfigError
from smplify.render.software_renderer import rasterize

__all__ = ["TexelMap", "texel_map", "GUTTER", "MAX_CACHED_SIZE"]

GUTTER = 4
#: Texel maps up to this size are kept in the cache folder (1024: about 9 MB, read in ~30 ms).
MAX_CACHED_SIZE = 2048
_VERSION = 1
_CACHE: dict[tuple[str, int], "TexelMap"] = {}
_LOCK = threading.Lock()


@dataclasses.dataclass(frozen=True, eq=False)
class TexelMap:
    """The covered texels of a ``size x size`` texture (row-major order).

    Attributes:
        size: texture side in texels.
        rows, cols: ``(N,)`` int64 texel rows and columns.
        face: ``(N,)`` int64 the face each texel's centre lies in.
        bary: ``(N, 3)`` float32 barycentrics of the texel centre in that face (texture space).
        gutter_dst, gutter_src: ``(G,)`` int64 flat texel indices: ``texture.flat[dst] = texture.flat[src]``.
        interp: ``(N, V)`` sparse barycentric weights over the body's vertices: ``interp @ X``
            interpolates any per-vertex quantity ``X`` ``(V, C)`` at the texels.
    """

    size: int
    rows: np.ndarray
    cols: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    gutter_dst: np.ndarray
    gutter_src: np.ndarray
    interp: sp.csr_matrix

    @property
    def flat(self) -> np.ndarray:
        """``(N,)`` flat texel indices ``rows * size + cols``."""
        return self.rows * self.size + self.cols

    def fill_gutter(self, texture: np.ndarray) -> np.ndarray:
        """Copy covered texels into the gutter of ``texture`` ``(size, size, C)`` in place; returns it."""
        flat = texture.reshape(self.size * self.size, -1)
        flat[self.gutter_dst] = flat[self.gutter_src]
        return texture


def _interp(layout: UVLayout, face: np.ndarray, bary: np.ndarray) -> sp.csr_matrix:
    n, nv = len(face), int(layout.faces.max()) + 1
    return sp.csr_matrix((bary.ravel(), layout.faces[face].ravel(), np.arange(0, 3 * n + 1, 3)), shape=(n, nv))


def _build(layout: UVLayout, size: int) -> TexelMap:
    fr = rasterize(layout.uv.astype(np.float64) * size, np.ones(len(layout.uv)), layout.face_uv, size, size)
    covered = np.zeros((size, size), bool)
    covered[fr.ys, fr.xs] = True
    dist, (iy, ix) = ndimage.distance_transform_edt(~covered, return_indices=True)
    dst = np.flatnonzero((dist > 0) & (dist <= GUTTER))
    src = (iy * size + ix).ravel()[dst]
    bary = fr.bary.astype(np.float32)
    return TexelMap(size, fr.ys, fr.xs, fr.face, bary, dst, src, _interp(layout, fr.face, bary))


def _cache_file(layout: UVLayout, size: int) -> Path:
    return cache_dir() / f"texels_v{_VERSION}_{layout.key}_{size}.npz"


def _load(layout: UVLayout, size: int) -> TexelMap | None:
    try:
        with np.load(_cache_file(layout, size)) as d:
            a = {k: d[k].astype(np.int64) for k in ("rows", "cols", "face", "gutter_dst", "gutter_src")}
            bary = d["bary"]
    except (OSError, ValueError, KeyError):
        return None
    return TexelMap(size, a["rows"], a["cols"], a["face"], bary, a["gutter_dst"], a["gutter_src"],
                    _interp(layout, a["face"], bary))


def _save(layout: UVLayout, m: TexelMap) -> None:
    path = _cache_file(layout, m.size)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
        np.savez(tmp, rows=m.rows.astype(np.int32), cols=m.cols.astype(np.int32), face=m.face.astype(np.int32),
                 bary=m.bary, gutter_dst=m.gutter_dst.astype(np.int32), gutter_src=m.gutter_src.astype(np.int32))
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache folder only costs the rebuild next time


def texel_map(layout: UVLayout, size: int) -> TexelMap:
    """The :class:`TexelMap` of ``layout`` at ``size`` (16..8192): built once, kept in memory and,
    up to :data:`MAX_CACHED_SIZE`, in the cache folder (``$SMPLIFY_CACHE_DIR``)."""
    if not (isinstance(size, int) and 16 <= size <= 8192):
        raise ConfigError(f"texture size must be a whole number of texels in 16..8192, got {size}")
    key = (layout.key, size)
    with _LOCK:
        m = _CACHE.get(key)
        if m is None:
            m = _load(layout, size) if size <= MAX_CACHED_SIZE else None
            if m is None:
                m = _build(layout, size)
                if size <= MAX_CACHED_SIZE:
                    _save(layout, m)
            _CACHE[key] = m
        return m
