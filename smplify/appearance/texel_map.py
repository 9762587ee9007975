"""`TexelMap`: which face, and where in it, each texel of a texture of a given size shows.

Built once per layout and size by rasterising the layout's triangles in texture space with the
software renderer's rasteriser (texel centres inside a triangle), plus a gutter: the uncovered
texels within :data:`GUTTER` texels of a covered one copy their nearest covered texel, so
bilinear filtering and mipmaps at island edges never blend in the empty background.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import scipy.sparse as sp
from scipy import ndimage

from smplify.appearance.uv_layout import UVLayout
from smplify.errors import ConfigError
from smplify.render.software_renderer import rasterize

__all__ = ["TexelMap", "texel_map", "GUTTER"]

GUTTER = 4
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


def _build(layout: UVLayout, size: int) -> TexelMap:
    fr = rasterize(layout.uv.astype(np.float64) * size, np.ones(len(layout.uv)), layout.face_uv, size, size)
    covered = np.zeros((size, size), bool)
    covered[fr.ys, fr.xs] = True
    dist, (iy, ix) = ndimage.distance_transform_edt(~covered, return_indices=True)
    gut = (dist > 0) & (dist <= GUTTER)
    dst = np.flatnonzero(gut)
    src = (iy * size + ix).ravel()[dst]
    n, nv = len(fr.face), int(layout.faces.max()) + 1
    interp = sp.csr_matrix((fr.bary.astype(np.float32).ravel(),
                            (np.repeat(np.arange(n), 3), layout.faces[fr.face].ravel())), shape=(n, nv))
    return TexelMap(size, fr.ys, fr.xs, fr.face, fr.bary.astype(np.float32), dst, src, interp)


def texel_map(layout: UVLayout, size: int) -> TexelMap:
    """The :class:`TexelMap` of ``layout`` at ``size`` (16..8192), built once per process."""
    if not (isinstance(size, int) and 16 <= size <= 8192):
        raise ConfigError(f"texture size must be a whole number of texels in 16..8192, got {size}")
    key = (layout.key, size)
    with _LOCK:
        m = _CACHE.get(key)
        if m is None:
            m = _CACHE[key] = _build(layout, size)
        return m
