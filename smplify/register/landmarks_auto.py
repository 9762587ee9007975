"""Automatic 3D landmarks: render the scan from a ring of virtual cameras, run the bundled
BlazePose on each picture, triangulate (:mod:`smplify.register.triangulate`).

This gives the rigid search a semantically right start where closest-point ICP has none (a
front and a back are alike to ICP). The labelling is made consistent across views, then settled
as a whole by the body's own chirality: with +y up, the body's left (left minus right shoulders
and hips) is ``up x front``, where the front is the nose's side of the ears and the toes' side
of the heels (:func:`_front`). Points that end far from the
scan's surface are dropped, and those on the skin (the face's, the knuckles') are put on it. When the triangulated head is below the ankles the scan's up axis
was estimated upside down; :func:`detect_landmarks` says so and the caller turns the scan.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from smplify.register.bone_cue import bone_cue, sensor_camera
from smplify.register.landmarks import LANDMARK_NAMES, MIN_LANDMARKS, Landmarks
from smplify.register.render_mesh import ring_cameras, scan_render_mesh, to_camera
from smplify.register.scan import Scan
from smplify.register.scan_problem import FACE_LANDMARKS
from smplify.register.triangulate import projection_matrix, triangulate_views

__all__ = ["detect_landmarks", "render_views", "vet_on_scan", "FLIP", "AutoLandmarks"]

_N = LANDMARK_NAMES
#: each BlazePose-33 point's left/right partner (itself on the midline)
FLIP = np.array([_N.index(n.replace("left", "#").replace("right", "left").replace("#", "right")) for n in _N])

_DETECTOR = None
#: the points on the skin: the face's and the hands' knuckles (pinky, index, thumb), not the joints
_FACE = np.arange(len(_N)) < FACE_LANDMARKS.stop
_ON_SKIN = np.isin(np.arange(len(_N)), np.r_[np.arange(FACE_LANDMARKS.stop), np.arange(17, 23)])


def _detector():
    global _DETECTOR
    if _DETECTOR is None:
        from smplify.detectors.blazepose import BlazePoseDetector

        # one onnxruntime thread, as the fit's one torch thread: on a busy 2-core host a second
        # thread's spin-waits cost CPU seconds and gain no wall time on 300x400 renders
        _DETECTOR = BlazePoseDetector(max_people=1, refine=True, num_threads=1)
    return _DETECTOR


class AutoLandmarks(Landmarks):
    """:class:`Landmarks` plus ``upside_down``: the triangulated body stands on its head."""

    upside_down: bool = False


def render_views(scan: Scan, n_views: int, renderer=None, sensor: bool = False):
    """``[(bgr uint8 (H, W, 3), camera, R, eye)]`` renders of the scan around its up axis, and
    with ``sensor`` one more from its sensor's side (single-view scans: :mod:`smplify.register.bone_cue`).

    The software renderer by default: 6 views of a 15k-splat cloud take it about 0.3 s CPU,
    where pyrender costs 1-1.5 s more in a fresh process (its import and the OpenGL probe), and
    the detector's landmarks on its pictures were no worse (docs/tuning.md)."""
    from smplify.render.renderer import get_renderer
    from smplify.render.scene import RenderScene, SceneMesh

    r = renderer or get_renderer("software")
    verts, faces = scan_render_mesh(scan)
    cams = ring_cameras(scan.points, n_views)
    if sensor and scan.viewpoint is not None:
        cams.append((cams[0][0], *sensor_camera(scan.points, scan.viewpoint, cams[0][2])))
    out = []
    for cam, R, eye in cams:
        scene = RenderScene((SceneMesh(to_camera(verts, R, eye), faces, (0.78, 0.74, 0.70)),), cam,
                            light_dir=(-0.2, -0.4, -0.9), ambient=0.3)
        o = r.render(scene)
        bg = np.full(o.color.shape, 0.35, np.float32)
        img = o.color + bg * (1.0 - o.coverage[..., None])
        out.append(((np.clip(img[..., ::-1], 0, 1) * 255).astype(np.uint8), cam, R, eye))
    return out


def _horizontal_unit(v: np.ndarray) -> np.ndarray | None:
    v = np.array(v, np.float64)
    v[1] = 0.0
    n = np.linalg.norm(v)
    return v / n if np.isfinite(v).all() and n > 1e-6 else None


def _front(X: np.ndarray) -> np.ndarray | None:
    """``(3,)`` the body's horizontal front from labelling-free cues (they point the same way
    whichever side is called left), or ``None``: the sum of the unit directions ears -> nose
    and, per foot, heel -> toe. The nose alone is not enough: on a single-view depth scan
    seen from the front one ear is hidden and the other triangulates beside the head, so the
    nose-ears direction can end 80-120 degrees off (3 of 8 bench depth scans were mirrored by
    it) while the feet still point forward."""
    idx = {n: i for i, n in enumerate(_N)}
    ears = [X[idx[k]] for k in ("left_ear", "right_ear") if np.isfinite(X[idx[k]]).all()]
    cues = [X[idx["nose"]] - np.mean(ears, 0)] if ears else []
    cues += [X[idx[f"{s}_foot_index"]] - X[idx[f"{s}_heel"]] for s in ("left", "right")]
    units = [u for u in map(_horizontal_unit, cues) if u is not None]
    return _horizontal_unit(np.sum(units, 0)) if units else None


def _chirality_flip(X: np.ndarray) -> bool:
    """True when the labelling is mirrored: the body's left (left minus right shoulders and
    hips) is not ``up x front``."""
    idx = {n: i for i, n in enumerate(_N)}
    sides = [X[idx[f"left_{p}"]] - X[idx[f"right_{p}"]] for p in ("shoulder", "hip")]
    sides = [d for d in sides if np.isfinite(d).all()]
    front = _front(X)
    if front is None or not sides:
        return False
    return float(np.cross([0.0, 1.0, 0.0], front) @ np.sum(sides, 0)) < 0


def vet_on_scan(X: np.ndarray, points: np.ndarray, max_surface_dist: float,
                face_snap: float, knuckles: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(X (33, 3), ok (33,))``: triangulated points ``X`` (NaN where missing) against the
    scan's ``points (N, 3)``: those over ``max_surface_dist`` from it dropped (NaN), the face's
    and the knuckles' within ``face_snap`` of it moved onto its nearest point. Those lie on the
    skin; triangulated, the face's float 1-4 cm off it (docs/tuning.md); a body joint lies inside.
    ``knuckles=False`` for single-view scans: a hidden hand's nearest scan point is another
    part's (the depth v2v lost 1.3 mm with them)."""
    X = np.array(X, np.float64)
    ok = np.isfinite(X).all(1)
    if ok.any():
        d, j = cKDTree(points).query(np.where(ok[:, None], X, 0.0))
        ok &= d < max_surface_dist
        snap = ok & (_ON_SKIN if knuckles else _FACE) & (d < face_snap)
        X[snap] = points[j[snap]]
    X[~ok] = np.nan
    return X, ok


def detect_landmarks(scan: Scan, n_views: int = 6, max_err_frac: float = 0.04,
                     max_surface_dist: float = 0.12, face_snap: float = 0.05) -> AutoLandmarks | None:
    """Automatic landmarks of ``scan``, or ``None`` when the detector finds no person in at
    least two views (a non-human object, a scan too sparse to look like a body). Points over
    ``max_surface_dist`` (m) from the scan are dropped; face and knuckle points within
    ``face_snap`` of it are moved onto its nearest point (:func:`vet_on_scan`)."""
    views = render_views(scan, n_views, sensor=True)
    sensor_view = views[n_views:]
    views = views[:n_views]
    det = _detector()
    uv = np.zeros((n_views, len(_N), 2))
    conf = np.zeros((n_views, len(_N)))
    for v, (img, *_r) in enumerate(views):
        people = det.detect(img)
        if people:
            uv[v], conf[v] = people[0].xy, people[0].conf
    seen = (conf.max(1) > 0)
    if seen.sum() < 2:
        return None
    P = np.stack([projection_matrix(cam.K(), R, eye) for _img, cam, R, eye in views])
    H = views[0][1].height
    X, nv, _ = triangulate_views(P[seen], uv[seen], conf[seen], FLIP, max_err_frac * H)
    X, ok = vet_on_scan(X, scan.points, max_surface_dist, face_snap, knuckles=scan.viewpoint is None)
    if ok.sum() < MIN_LANDMARKS:
        return None
    if _chirality_flip(X):
        X = X[FLIP]
        nv = nv[FLIP]
        ok = ok[FLIP]
    w = np.where(ok, np.clip(nv / 3.0, 0.0, 1.0), 0.0)
    lm = AutoLandmarks(np.nan_to_num(X), w, "auto", views=nv)
    for img, cam, R, eye in sensor_view:
        people = det.detect(img)
        cue = bone_cue(people[0], cam.K(), R, eye, np.where(ok[:, None], X, np.nan), FLIP) if people else None
        if cue is not None:
            lm.bone_dir, lm.bone_conf = cue
    head = [X[i] for i in (_N.index("nose"), _N.index("left_shoulder"), _N.index("right_shoulder")) if ok[i]]
    feet = [X[i] for i in (_N.index("left_ankle"), _N.index("right_ankle")) if ok[i]]
    lm.upside_down = bool(head and feet and np.mean([p[1] for p in head]) < np.mean([p[1] for p in feet]))
    if lm.upside_down:  # the caller turns the points over, not the cue's directions
        lm.bone_dir = lm.bone_conf = None
    return lm
