"""`UVLayout`: a body model's texture coordinates, and the mesh split along its seams.

Texture coordinates follow glTF: ``(0, 0)`` is the top-left corner of the texture image, ``u``
runs to the right and ``v`` down (OBJ files store ``1 - v``). A layout gives every corner of
every face its own coordinate, so a vertex on a seam has one coordinate per side.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from smplify.errors import ShapeError

__all__ = ["UVLayout", "SeamSplit", "faces_digest"]


def faces_digest(faces: np.ndarray) -> str:
    """A short digest of a face array (which vertices, in which order), to match layouts to meshes."""
    f = np.ascontiguousarray(np.asarray(faces, np.int64))
    return hashlib.sha1(f.tobytes() + str(f.shape).encode()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class SeamSplit:
    """The mesh with one vertex per (vertex, texture coordinate) pair, as textured formats need.

    Attributes:
        vertex: ``(T,)`` int64, the body vertex each split vertex copies.
        uv: ``(T, 2)`` float32 glTF texture coordinates of the split vertices.
        faces: ``(F, 3)`` int64 faces over the split vertices (same order as the body's faces).
    """

    vertex: np.ndarray
    uv: np.ndarray
    faces: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class UVLayout:
    """Texture coordinates of a body model's faces.

    Attributes:
        uv: ``(T, 2)`` float32 glTF texture coordinates in ``[0, 1]``.
        face_uv: ``(F, 3)`` int64, the coordinate of each corner of each face (aligned with the
            body model's ``faces``).
        faces: ``(F, 3)`` int64, the body model's faces this layout belongs to.
        source: where the coordinates came from (for messages).
        key: digest of the faces and coordinates (caches of texel maps are keyed by it).
    """

    uv: np.ndarray
    face_uv: np.ndarray
    faces: np.ndarray
    source: str = ""
    key: str = dataclasses.field(init=False, default="")

    def __post_init__(self) -> None:
        uv = np.asarray(self.uv, np.float32)
        fuv = np.asarray(self.face_uv, np.int64)
        f = np.asarray(self.faces, np.int64)
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise ShapeError(f"uv has shape {uv.shape}, expected (T, 2)")
        if fuv.shape != f.shape or f.ndim != 2 or f.shape[1] != 3:
            raise ShapeError(f"face_uv {fuv.shape} and faces {f.shape} must both be (F, 3)")
        if fuv.size and (fuv.min() < 0 or fuv.max() >= len(uv)):
            raise ShapeError(f"face_uv indexes coordinates 0..{int(fuv.max())}, but there are {len(uv)}")
        object.__setattr__(self, "uv", uv)
        object.__setattr__(self, "face_uv", fuv)
        object.__setattr__(self, "faces", f)
        h = hashlib.sha1(uv.tobytes() + fuv.tobytes()).hexdigest()[:16]
        object.__setattr__(self, "key", faces_digest(f) + h)

    def split(self) -> SeamSplit:
        """One vertex per distinct (body vertex, texture coordinate) pair (seams doubled); computed once."""
        s = self.__dict__.get("_split")
        if s is None:
            pairs = self.faces.ravel() * len(self.uv) + self.face_uv.ravel()
            uniq, inverse = np.unique(pairs, return_inverse=True)
            v, t = np.divmod(uniq, len(self.uv))
            s = SeamSplit(v, self.uv[t], inverse.reshape(self.faces.shape).astype(np.int64))
            self.__dict__["_split"] = s
        return s

    def corner_uv(self) -> np.ndarray:
        """``(F, 3, 2)`` texture coordinates of each face's corners."""
        return self.uv[self.face_uv]
