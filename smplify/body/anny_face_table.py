"""The face correspondence table: mediapipe's 468 face-mesh points and COCO-WholeBody's 68 face
points as fixed points of anny's face surface.

The table (``smplify/body/data/anny_face_v1.npz``) is built once by
:mod:`smplify.body.face_table_build` (mediapipe's ``face_landmark`` model run on drawings of
anny's rest head, each point cast back onto the triangle it was drawn from) and shipped. Each
point is a barycentric mix of one triangle's 3 vertices (``mp468_vertices (468, 3)``,
``mp468_weights (468, 3)``); the 68 points are mixes of up to 6 vertices (``face68_*``, a point
between two mediapipe points on one of their contours).

**The 68 points** (300-W's order, which COCO-WholeBody's face uses; "right" is the person's own)
are placed along mediapipe's contours (the edges of ``FACEMESH_FACE_OVAL``, ``_LIPS``,
``_LEFT_EYE``, ... in mediapipe's ``face_mesh_connections.py``), each chain sampled at equal
arc length on anny's rest face (:data:`FACE68_CHAINS`): jaw 0-16 from the right cheek at eye
level (mediapipe 234) under the chin (152) to the left (454); brows 17-21 / 22-26 the upper
brow edges, outer to inner on the right, inner to outer on the left; nose bridge 27-30 from the
nasion (168) to the tip (1); nostrils 31-35 right ala (98), 97, subnasale (2), 326, left ala
(327); eyes 36-41 / 42-47 from the outer (right) or inner (left) corner over the upper lid and
back under the lower; outer lips 48-59 from the right corner (61) over the upper lip to the left
corner (291) and back under the lower; inner lips 60-67 likewise (78, 308). The jaw line of
300-W is drawn where the face's outline is seen; these are fixed surface points, so they drift
off the outline when the head turns far (as every fixed-vertex model's do).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from smplify.errors import ModelFileError

__all__ = ["TABLE_PATH", "FACE68_CHAINS", "face_rows", "derive_face68", "load_table"]

TABLE_PATH = Path(__file__).resolve().parent / "data" / "anny_face_v1.npz"

# (first 300-W index, mediapipe chain, fractions of the chain's arc length). Chains run along
# edges of mediapipe's published contour sets (checked by the table's builder).
_OVAL_R_TO_L = (234, 93, 132, 58, 172, 136, 150, 149, 176, 148, 152, 377, 400, 378, 379, 365, 397,
                288, 361, 323, 454)
_EYE_R_UP = (33, 246, 161, 160, 159, 158, 157, 173, 133)
_EYE_R_LO = (133, 155, 154, 153, 145, 144, 163, 7, 33)
_EYE_L_UP = (362, 398, 384, 385, 386, 387, 388, 466, 263)
_EYE_L_LO = (263, 249, 390, 373, 374, 380, 381, 382, 362)
_LIP_OUT_UP = (61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291)
_LIP_OUT_LO = (291, 375, 321, 405, 314, 17, 84, 181, 91, 146, 61)
_LIP_IN_UP = (78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308)
_LIP_IN_LO = (308, 324, 318, 402, 317, 14, 87, 178, 88, 95, 78)
_thirds = (0.0, 1 / 3, 2 / 3)

FACE68_CHAINS: tuple[tuple[int, tuple[int, ...], tuple[float, ...]], ...] = (
    (0, _OVAL_R_TO_L, tuple(i / 16 for i in range(17))),
    (17, (70, 63, 105, 66, 107), tuple(i / 4 for i in range(5))),
    (22, (336, 296, 334, 293, 300), tuple(i / 4 for i in range(5))),
    (27, (168, 6, 197, 195, 5, 4, 1), (0.0, 1 / 3, 2 / 3, 1.0)),
    (31, (98, 97, 2, 326, 327), tuple(i / 4 for i in range(5))),
    (36, _EYE_R_UP, _thirds + (1.0,)),
    (40, _EYE_R_LO, (1 / 3, 2 / 3)),
    (42, _EYE_L_UP, _thirds + (1.0,)),
    (46, _EYE_L_LO, (1 / 3, 2 / 3)),
    (48, _LIP_OUT_UP, tuple(i / 6 for i in range(7))),
    (55, _LIP_OUT_LO, tuple(i / 6 for i in range(1, 6))),
    (60, _LIP_IN_UP, tuple(i / 4 for i in range(5))),
    (65, _LIP_IN_LO, (0.25, 0.5, 0.75)),
)


def _sample(chain: tuple[int, ...], fracs, P: np.ndarray):
    """``(index a, index b, t)`` per fraction: the point ``(1 - t) P[a] + t P[b]`` at that
    fraction of the chain's arc length (``P (468, 3)``)."""
    pts = P[list(chain)]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    out = []
    for f in fracs:
        i = int(np.clip(np.searchsorted(cum, f, side="right") - 1, 0, len(seg) - 1))
        t = (f - cum[i]) / max(cum[i + 1] - cum[i], 1e-12)
        out.append((chain[i], chain[i + 1], float(np.clip(t, 0.0, 1.0))))
    return out


def derive_face68(vidx: np.ndarray, bary: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 68 points from the 468 (see the module doc).

    Args:
        vidx: ``(468, 3)`` vertex indices; bary: ``(468, 3)`` weights; X: ``(V, 3)`` rest mesh.
    Returns:
        ``(68, 6)`` vertex indices and ``(68, 6)`` weights (summing to 1).
    """
    P = (X[vidx] * bary[..., None]).sum(1)
    vi = np.zeros((68, 6), np.int64)
    w = np.zeros((68, 6))
    for start, chain, fracs in FACE68_CHAINS:
        for k, (a, b, t) in enumerate(_sample(chain, fracs, P)):
            vi[start + k] = np.concatenate([vidx[a], vidx[b]])
            w[start + k] = np.concatenate([(1 - t) * bary[a], t * bary[b]])
    return vi, w


@lru_cache(maxsize=1)
def load_table(path: str = str(TABLE_PATH)) -> dict[str, np.ndarray]:
    """The shipped table's arrays; :class:`ModelFileError` when it is missing or unreadable."""
    try:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError) as e:
        raise ModelFileError(f"the face table {path} is missing or unreadable ({e}); reinstall smplify "
                             "or rebuild it with `python -m smplify.body.face_table_build`") from e


def face_rows(num_vertices: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Vertex regressors of the face points: ``face{i}`` (68) and ``mp_face{i}`` (468) ->
    ``(vertex indices, weights)``."""
    t = load_table()
    out = {}
    for prefix, key in (("mp_face", "mp468"), ("face", "face68")):
        vi, w = t[f"{key}_vertices"], t[f"{key}_weights"]
        if vi.max() >= num_vertices:
            raise ModelFileError(f"the face table {TABLE_PATH} is for another anny mesh; rebuild it")
        for i in range(len(vi)):
            u, inv = np.unique(vi[i], return_inverse=True)      # a vertex shared by two triangles
            wu = np.bincount(inv, weights=w[i], minlength=len(u))
            out[f"{prefix}{i}"] = (u[wu > 0], wu[wu > 0])
    return out
