"""The detector's guess for a single-view scan's bone directions, hidden limbs included.

A depth scan shows one side of the person. Rendered from its own sensor's side, it looks like
the photo the detector was trained on, and BlazePose's world landmarks (metres, the camera's
axes) place every joint, the ones behind the body too. Turned into the registration frame,
their unit bone directions (:data:`~smplify.fitting.terms.bone_directions.CUE_BONES`'s limb
bones) feed :mod:`smplify.fitting.terms.scan_bone_directions`. On the bench's 8 depth scans
they were 3-40 degrees from the truth's per limb bone, the hidden arms' included
(docs/tuning.md), where the scan terms alone left a hidden hand 340-590 mm off.

The detector's left and right are taken as they are or mirrored, whichever puts its 2D points
nearer the triangulated landmarks' projections (whose labelling is settled by the body's
chirality).
"""

from __future__ import annotations

import numpy as np

from smplify.fitting.terms.bone_directions import CUE_BONES, ray_rotation
from smplify.register.landmarks import LANDMARK_NAMES
from smplify.register.triangulate import projection_matrix, reprojection_error

__all__ = ["LIMB_BONES", "sensor_camera", "bone_cue"]

#: the arms' and legs' bones of CUE_BONES (not the feet, whose guess was 24-115 degrees off on
#: the bench's depth scans, nor the torso's sides, which the scan shows best)
LIMB_BONES = 8
_IA = np.array([LANDMARK_NAMES.index(a) for a, _ in CUE_BONES[:LIMB_BONES]])
_IB = np.array([LANDMARK_NAMES.index(b) for _, b in CUE_BONES[:LIMB_BONES]])


def sensor_camera(points: np.ndarray, viewpoint: np.ndarray, ring_eye: np.ndarray):
    """``(R world->camera (3, 3), eye (3,))`` of a view from the sensor's side of the scan, at
    the distance of the landmark ring's views (``ring_eye``), so the person fills the picture
    as in those."""
    from smplify.register.render_mesh import look_at

    lo, hi = np.percentile(points, [1, 99], axis=0)
    centre = 0.5 * (lo + hi)
    v = np.asarray(viewpoint, np.float64) - centre
    eye = centre + np.linalg.norm(ring_eye - centre) * v / max(np.linalg.norm(v), 1e-9)
    return look_at(eye, centre), eye


def _units(X: np.ndarray) -> np.ndarray:
    """``(E, 3)`` unit limb-bone directions of BlazePose-33 points ``X (33, 3)`` (NaN where missing)."""
    d = X[_IB] - X[_IA]
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return np.where(n > 1e-4, d / np.maximum(n, 1e-4), np.nan)


def _mirrored(person, K: np.ndarray, R: np.ndarray, eye: np.ndarray, X: np.ndarray, flip: np.ndarray) -> bool:
    """True when the detector's labelling is the mirror of the triangulated one: the
    triangulated points ``X (33, 3)`` project nearer its points with left and right swapped."""
    ok = np.isfinite(X).all(1)
    if not ok.any():
        return False
    P = projection_matrix(K, R, eye)[None]
    X0 = np.where(ok[:, None], X, 0.0)
    xy, conf = person.xy[:33], person.conf[:33]
    err = [float(np.nansum(conf * ok * reprojection_error(P, X0, xy[f][None])[0])) for f in (np.arange(33), flip)]
    return err[1] < err[0]


def bone_cue(person, K: np.ndarray, R: np.ndarray, eye: np.ndarray, triangulated: np.ndarray,
             flip: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(dirs (E, 3), conf (E,))`` the limb bones' unit directions in the registration frame
    from one detected person's world landmarks, or ``None`` without them.

    Args:
        person: a :class:`~smplify.keypoints.Keypoints2D` of the bundled detector (with ``points3d``).
        K: ``(3, 3)`` the view's intrinsics. R: ``(3, 3)`` its rotation world -> camera; eye ``(3,)``.
        triangulated: ``(33, 3)`` the triangulated landmarks (NaN where missing).
        flip: ``(33,)`` each point's left/right partner.
    """
    p3 = getattr(person, "points3d", None)
    if p3 is None or p3.frame != "camera_axes":
        return None
    xy, c2 = person.xy[:33], person.conf[:33]
    if not (c2 > 0).any():
        return None
    cam = p3.xyz[:33].astype(np.float64) @ ray_rotation(K, np.average(xy, axis=0, weights=c2)).T
    world = cam @ R                       # camera axes -> registration frame (R^T x, rows)
    u = _units(world[flip] if _mirrored(person, K, R, eye, triangulated, flip) else world)
    conf = np.isfinite(u).all(1).astype(np.float32)
    return np.nan_to_num(u).astype(np.float32), conf
