"""Starting points of a fit: orientation hypotheses and the similar-triangles depth.

A body facing the camera (model ``+z`` towards the camera, ``+y`` up) is the model frame turned
180 degrees about the camera's x axis, since OpenCV's y points down and z away from the camera.
Hypothesis ``yaw`` first turns the body about its own up axis, so ``R = Rx(pi) @ Ry(yaw)``.

Depth: a segment of 3D length ``L`` (metres) seen ``l`` pixels long at focal ``f`` lies at about
``z = f * L / l`` (similar triangles). Foreshortening only shortens ``l``, so the longest-looking
torso segment gives the least biased estimate.
"""

from __future__ import annotations

import math

import numpy as np
import roma
import torch

# the name classes live with the layouts (the people ranking needs them too)
from smplify.keypoints.parts import keypoint_classes, part_classes

__all__ = ["yaw_rotvec", "oriented_rotvec", "torso_roll", "body_axis_angle", "facing_rotvec", "estimate_depth",
           "initial_translation", "TORSO_JOINTS", "keypoint_classes", "part_classes"]

#: Keypoints of the camera stage (SMPLify fits the camera on the torso first).
TORSO_JOINTS = ("left_shoulder", "right_shoulder", "left_hip", "right_hip", "neck", "mid_hip",
                "pelvis", "thorax")

def yaw_rotvec(yaw_rad: float | torch.Tensor) -> torch.Tensor:
    """Axis-angle ``(..., 3)`` of ``Rx(pi) @ Ry(yaw)``: the body facing the camera, turned by ``yaw``.

    ``yaw = 0``: facing the camera; ``pi``: back to the camera; ``pi/2``: the body's left side
    towards the camera... (rotation about the body's up axis, right-handed in the model frame).
    """
    yaw = torch.as_tensor(yaw_rad, dtype=torch.float32)
    ry = roma.rotvec_to_rotmat(torch.stack([torch.zeros_like(yaw), yaw, torch.zeros_like(yaw)], -1))
    rx = roma.rotvec_to_rotmat(torch.tensor([math.pi, 0.0, 0.0]))
    return roma.rotmat_to_rotvec(rx @ ry)


def oriented_rotvec(yaw_rad: float | torch.Tensor, roll_rad: float | torch.Tensor) -> torch.Tensor:
    """Axis-angle ``(..., 3)`` of ``Rz(roll) @ Rx(pi) @ Ry(yaw)``: :func:`yaw_rotvec` turned in the
    image plane by ``roll`` (about the camera's optical axis; positive turns the body's up
    direction from the image's up towards its right, i.e. clockwise on screen)."""
    yaw = torch.as_tensor(yaw_rad, dtype=torch.float32)
    roll = torch.as_tensor(roll_rad, dtype=torch.float32).expand_as(yaw)
    rz = roma.rotvec_to_rotmat(torch.stack([torch.zeros_like(roll), torch.zeros_like(roll), roll], -1))
    return roma.rotmat_to_rotvec(rz @ roma.rotvec_to_rotmat(yaw_rotvec(yaw)))


def torso_roll(xy: np.ndarray, conf: np.ndarray, names) -> float:
    """In-plane angle (radians) of the 2D body axis from the image's up (:func:`body_axis_angle`:
    hips -> shoulders, or the keypoints that stand in for them; ``atan2(dx, -dy)``, positive
    clockwise on screen); 0 when it cannot be measured. A lying or bending person's hypotheses
    start rolled by it, so the camera stage starts with the torso along its 2D direction instead
    of upright, and the gravity prior fades out as it nears 90 degrees."""
    a = body_axis_angle(xy, conf, names)
    return 0.0 if a is None else a


#: keypoints that stand for the lower and the upper end of the body's 2D axis, by preference
_AXIS_ENDS = ((("left_hip", "right_hip"), ("left_knee", "right_knee"), ("left_ankle", "right_ankle")),
              (("left_shoulder", "right_shoulder"), ("left_ear", "right_ear"), ("nose",)))


def body_axis_angle(xy: np.ndarray, conf: np.ndarray, names) -> float | None:
    """Angle (radians, ``atan2(dx, -dy)``) of the body's 2D axis from the image's up: from the
    visible hips (else knees, else ankles) to the visible shoulders (else ears, else the nose),
    each end the mean of whichever of its pair is visible; ``None`` when either end is missing,
    so a missing hip or shoulder does not hide a lying person."""
    idx = {n: i for i, n in enumerate(names)}
    ends = []
    for options in _AXIS_ENDS:
        pt = None
        for group in options:
            vis = [idx[n] for n in group if n in idx and conf[idx[n]] > 0]
            if vis:
                pt = xy[vis].mean(0)
                break
        if pt is None:
            return None
        ends.append(pt)
    d = ends[1] - ends[0]
    if float(np.hypot(d[0], d[1])) < 1e-6:
        return None
    return float(math.atan2(d[0], -d[1]))


def facing_rotvec() -> torch.Tensor:
    """``(3,)`` global orientation of a body facing the camera upright."""
    return yaw_rotvec(0.0)


def _segment(points: np.ndarray, conf: np.ndarray, names, a: str, b: str):
    idx = {n: i for i, n in enumerate(names)}
    if a in idx and b in idx and conf[idx[a]] > 0 and conf[idx[b]] > 0:
        return points[idx[b]] - points[idx[a]]
    return None


def _mid(points, conf, names, a, b):
    idx = {n: i for i, n in enumerate(names)}
    if a in idx and b in idx and conf[idx[a]] > 0 and conf[idx[b]] > 0:
        return 0.5 * (points[idx[a]] + points[idx[b]])
    return None


def estimate_depth(xy: np.ndarray, conf: np.ndarray, rest3d: np.ndarray, names, focal: float) -> float:
    """Depth (metres) of a person from its 2D keypoints and the rest body, by similar triangles.

    Args:
        xy: ``(K, 2)`` pixels; conf: ``(K,)`` (0 = missing), both in the layout ``names``.
        rest3d: ``(K, 3)`` the same keypoints on the rest body, metres.
        names: the ``K`` joint names.
        focal: focal length, pixels.
    Returns:
        ``z`` in metres: from the torso (shoulder-hip segments) when visible, else from the
        vertical extent of the visible keypoints.
    """
    est = []
    one = np.ones(len(names), np.float32)
    for a, b in (("left_shoulder", "left_hip"), ("right_shoulder", "right_hip")):
        s2 = _segment(xy, conf, names, a, b)
        s3 = _segment(rest3d, one, names, a, b)
        if s2 is not None and s3 is not None:
            est.append((np.linalg.norm(s3), np.linalg.norm(s2)))
    m2s, m2h = _mid(xy, conf, names, "left_shoulder", "right_shoulder"), _mid(xy, conf, names, "left_hip", "right_hip")
    m3s, m3h = _mid(rest3d, one, names, "left_shoulder", "right_shoulder"), _mid(rest3d, one, names, "left_hip", "right_hip")
    if m2s is not None and m2h is not None and m3s is not None and m3h is not None:
        est.append((np.linalg.norm(m3s - m3h), np.linalg.norm(m2s - m2h)))
    est = [(L, l) for L, l in est if l > 1.0]
    if est:
        L, l = max(est, key=lambda e: e[1] / e[0])  # least foreshortened
        return float(np.clip(focal * L / l, 0.3, 200.0))
    vis = conf > 0
    if vis.sum() >= 2:
        h2 = float(np.ptp(xy[vis, 1])) if vis.any() else 0.0
        w2 = float(np.ptp(xy[vis, 0]))
        ext3 = rest3d[vis]
        h3 = float(np.ptp(ext3[:, 1]))
        w3 = float(np.ptp(ext3[:, 0]))
        l, L = (h2, h3) if h2 >= w2 else (w2, max(w3, 0.3))
        if l > 1.0 and L > 1e-3:
            return float(np.clip(focal * L / l, 0.3, 200.0))
    return 3.0


def initial_translation(model_kp: torch.Tensor, weight: torch.Tensor, target: torch.Tensor,
                        K: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
    """Translation that puts the weighted keypoint centroid of the body on the 2D one at ``depth``.

    Args:
        model_kp: ``(B, K, 3)`` keypoints of the oriented body with zero translation, metres.
        weight: ``(B, K)`` (0 = missing); target: ``(B, K, 2)`` pixels; K: ``(B, 3, 3)``;
        depth: ``(B,)`` metres.
    Returns:
        ``(B, 3)`` translation, metres.
    """
    w = weight / weight.sum(-1, keepdim=True).clamp_min(1e-9)
    c3 = (w[..., None] * model_kp).sum(1)
    c2 = (w[..., None] * target).sum(1)
    fx, fy, cx, cy = K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2]
    z = depth + c3[:, 2] * 0  # the centroid itself sits at ``depth``
    p = torch.stack([(c2[:, 0] - cx) / fx * z, (c2[:, 1] - cy) / fy * z, z], -1)
    return p - c3
