"""The 3D cue: the fitted body's bone directions against a person's own 3D keypoints.

A person may carry 3D keypoints (:attr:`Keypoints2D.points3d`: BlazePose's world landmarks, a
lifter's output from a user's file, an ONNX model's 3D). Their absolute positions are not
trusted (BlazePose's sit at the mid-hip, with an average body's size), but the direction each
limb bone points in, in the camera's axes, is what 2D keypoints cannot tell: whether a forearm
points towards the camera or away. The term compares unit bone directions only, so the cue's
size, origin and bone lengths never pull on the body, and robustly (a saturating cost), so a
cue that is wrong on one limb costs a bounded amount and the 2D can overrule it.

Data rows (:func:`cue_rows`, made by :func:`smplify.fitting.problem.prepare_problem` when any
person carries 3D points): ``cue_dir (B, E, 3)`` unit bone directions of :data:`CUE_BONES` in
the camera's axes and ``cue_conf (B, E)`` their confidences (0 where a bone's end is missing,
or for a person without a usable cue).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import torch

from smplify.fitting.objective import Term, scaled
from smplify.keypoints import get_layout

__all__ = ["BoneDirections", "CUE_BONES", "TORSO_BONES", "cue_rows", "ray_rotation", "bone_index", "bone_ends"]

#: Bones (joint-name pairs, parent end first) the cue compares: the limbs' long bones and feet,
#: and the torso's four sides (which carry the body's own turn and lean).
CUE_BONES: tuple[tuple[str, str], ...] = (
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("left_ankle", "left_foot_index"), ("right_ankle", "right_foot_index"),
    ("right_shoulder", "left_shoulder"), ("right_hip", "left_hip"),
    ("left_hip", "left_shoulder"), ("right_hip", "right_shoulder"),
)
#: The torso's sides among :data:`CUE_BONES` (what a ``torso_only`` stage, whose limbs hold the
#: starting pose, compares).
TORSO_BONES = frozenset({("right_shoulder", "left_shoulder"), ("right_hip", "left_hip"),
                         ("left_hip", "left_shoulder"), ("right_hip", "right_shoulder")})

#: The depth tilt (degrees out of the image plane) at which a bone's cost reaches half its
#: ceiling: BlazePose's world landmarks are off by a median 18.6 degrees per bone on Human3.6M
#: (bench_points3d.py); bench_e2e.py --jitter 3 chose it from 30 and 60 (docs/tuning.md).
CUE_SCALE_DEG = 60.0


def bone_index(layout: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ia (E,), ib (E,), present (E,) bool)``: the :data:`CUE_BONES` ends' indices in ``layout``
    (0 where absent) and which bones the layout has both ends of."""
    lay = get_layout(layout)
    ia, ib, ok = [], [], []
    for a, b in CUE_BONES:
        has = a in lay.joints and b in lay.joints
        ia.append(lay.index(a) if has else 0)
        ib.append(lay.index(b) if has else 0)
        ok.append(has)
    return np.array(ia), np.array(ib), np.array(ok)


@functools.lru_cache(maxsize=None)
def bone_ends(layout: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``(E,)`` keypoint indices of :data:`CUE_BONES`' start and end points in ``layout``, as
    tensors (cached: the terms index with them at every evaluation)."""
    ia, ib, _ = bone_index(layout)
    return torch.as_tensor(ia), torch.as_tensor(ib)


def ray_rotation(K: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``(3, 3)`` the rotation turning the optical axis onto the viewing ray through pixel ``uv``
    (the smallest such turn). A model that sees a person in a crop predicts their 3D as if looking
    straight at them; the camera sees an off-centre person along that ray instead."""
    ray = np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
    ray /= np.linalg.norm(ray)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, ray)
    s, c = np.linalg.norm(axis), float(ray @ z)
    if s < 1e-9:
        return np.eye(3)
    k = axis / s
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    ang = math.atan2(s, c)
    return np.eye(3) + math.sin(ang) * Kx + (1 - math.cos(ang)) * Kx @ Kx


def cue_rows(people: Sequence, cameras: Sequence, fit_layout: str, valid: np.ndarray,
             repeat: int) -> dict[str, torch.Tensor]:
    """``{"cue_dir": (P * repeat, E, 3), "cue_conf": (P * repeat, E)}`` for people of
    :class:`~smplify.keypoints.Keypoints2D` (each repeated ``repeat`` times, person-major), or
    ``{}`` when none carries usable 3D points (frames ``"camera"`` / ``"camera_axes"``; an
    ``"unknown"`` frame's directions mean nothing in the camera's axes). ``valid (K,)``: the fit
    layout's points the body regresses."""
    from smplify.keypoints import convert_layout

    ia, ib, present = bone_index(fit_layout)
    E = len(CUE_BONES)
    dirs, confs, any_cue = [], [], False
    for kp, cam in zip(people, cameras):
        d, c = np.zeros((E, 3), np.float32), np.zeros(E, np.float32)
        p3 = getattr(kp, "points3d", None)
        if p3 is not None and p3.frame in ("camera", "camera_axes"):
            xyz, conf = convert_layout(p3.xyz, p3.conf, p3.layout, fit_layout)
            xy2, c2 = convert_layout(kp.xy, kp.conf, kp.layout, fit_layout)
            vec = xyz[ib] - xyz[ia]
            if p3.frame == "camera_axes" and (c2 > 0).any():
                centre = np.average(xy2, axis=0, weights=c2)
                vec = vec @ ray_rotation(cam.K(), centre).T
            n = np.linalg.norm(vec, axis=1)
            ok = present & valid[ia] & valid[ib] & (n > 1e-4)
            c = np.where(ok, np.minimum(conf[ia], conf[ib]), 0.0).astype(np.float32)
            d = np.where(ok[:, None], vec / np.maximum(n, 1e-4)[:, None], 0.0).astype(np.float32)
            any_cue |= bool((c > 0).any())
        for _ in range(repeat):
            dirs.append(d), confs.append(c)
    if not any_cue:
        return {}
    return {"cue_dir": torch.as_tensor(np.stack(dirs)), "cue_conf": torch.as_tensor(np.stack(confs))}


class BoneDirections(Term):
    """``weight * sum_e c_e * d2_e / (d2_e + s^2)`` per problem: ``d2_e = (m_e - q_e)^2`` the
    squared difference of the depth components (camera ``z``) of the body's unit bone direction
    (its keypoints, camera frame) and the cue's (``cue_dir``), ``c_e`` the cue's confidence
    (``cue_conf``), ``s = sin(CUE_SCALE_DEG)``. A bone costs at most ``weight * c_e``. A ``torso_only``
    stage compares the torso's sides only (:data:`TORSO_BONES`). Sits out fits without a cue."""

    name = "bone_directions"
    needs = frozenset({"cue_dir", "cue_conf"})

    def prepare(self, stage, cfg, prob, free):
        if "cue_dir" not in prob.data:
            return None
        conf = prob.data["cue_conf"]
        if stage.torso_only:
            torso = torch.tensor([b in TORSO_BONES for b in CUE_BONES], dtype=conf.dtype)
            conf = conf * torso
        return {"cue_weight": conf}

    def energy(self, ev, weight):
        ia, ib = bone_ends(ev.out.layout)
        kp = ev.out.keypoints
        m = torch.nn.functional.normalize(kp[:, ib] - kp[:, ia], dim=-1, eps=1e-6)
        dz = m[..., 2] - ev.data["cue_dir"][..., 2]
        d2 = dz * dz
        s2 = math.sin(math.radians(CUE_SCALE_DEG)) ** 2
        return scaled(weight, (ev.data["cue_weight"] * d2 / (d2 + s2)).sum(-1))
