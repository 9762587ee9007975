"""Load a pose prior by kind, and the pose utilities the priors share (joint selection by name,
left/right mirroring, rotation noise).

``load_pose_prior("gmm" | "vae", body_model_name="anny")`` returns a ``torch.nn.Module`` with
``energy(pose (B, J-1, 3)) -> (B,)`` (non-negative, lower is more plausible; differentiable,
finite for any input, batched) and ``sample(n) -> (n, J-1, 3)``. The pose is the body model's
pose tensor (axis-angle per non-root joint, radians, :mod:`smplify.body.base` convention); the
prior picks its joints from it by name, so it only needs the body's joint names.
"""

from __future__ import annotations


import numpy as np
import roma
import torch

from smplify.errors import ConfigError

__all__ = [
    "PRIOR_JOINTS_CMU_MB", "joint_indices", "mirror_names", "mirror_pose",
    "add_rotation_noise", "geodesic_deg", "swing_twist", "compose_twist",
]

#: The joints the shipped cmu_mb priors model (22 x 3 = 66 numbers): every bone that moves in
#: the corpus except the root (the global orientation is excluded, as in SMPLify), the two rigid
#: hip bones (``LHipJoint``/``RHipJoint``: no degree of freedom in CMU's skeleton) and the hand's
#: finger and thumb bones (CMU records them coarsely or not at all; 2D body keypoints cannot
#: see them). Their pose entries are ignored by the energies and zero in samples.
PRIOR_JOINTS_CMU_MB: tuple[str, ...] = (
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LowerBack", "Spine", "Spine1",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "Neck", "Neck1", "Head",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightUpLeg", "RightLeg",
    "RightFoot", "RightToeBase",
)


def joint_indices(prior_joints, pose_joint_names) -> list[int]:
    """Column of each prior joint in a pose tensor whose joints are ``pose_joint_names``.

    Raises :class:`ConfigError` naming the missing joints.
    """
    names = list(pose_joint_names)
    missing = [j for j in prior_joints if j not in names]
    if missing:
        raise ConfigError(f"the body model's pose has no joints {missing}; this prior was trained "
                          f"for {list(prior_joints)[:4]}...; use a prior for this body model")
    return [names.index(j) for j in prior_joints]


def mirror_names(names) -> list[str]:
    """Left <-> right counterpart of each joint name (cmu_mb and SMPL spellings)."""
    pairs = (("Left", "Right"), ("LHip", "RHip"), ("LThumb", "RThumb"), ("left_", "right_"))
    out = []
    for n in names:
        m = n
        for a, b in pairs:
            if a in n:
                m = n.replace(a, b)
                break
            if b in n:
                m = n.replace(b, a)
                break
        out.append(m)
    return out


def mirror_pose(pose: np.ndarray, joint_names) -> np.ndarray:
    """Mirror ``(N, J, 3)`` axis-angle poses through the body's sagittal plane (``x -> -x``).

    Valid for a rig whose rest pose is left/right symmetric (anny, SMPL): joint ``j`` takes its
    counterpart's rotation with the axis reflected, ``(ax, ay, az) -> (ax, -ay, -az)``.
    """
    names = list(joint_names)
    idx = [names.index(m) for m in mirror_names(names)]
    return pose[:, idx] * np.array([1.0, -1.0, -1.0], dtype=pose.dtype)


def add_rotation_noise(pose: torch.Tensor, deg: float, columns, generator=None) -> torch.Tensor:
    """Compose each joint of ``columns`` with a rotation of exactly ``deg`` degrees about a
    uniformly random axis: ``R' = R_noise R``. ``pose (N, J, 3)`` axis-angle; returns a copy."""
    out = pose.clone().double()
    cols = list(columns)
    axis = torch.randn(pose.shape[0], len(cols), 3, generator=generator, dtype=torch.float64)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    noise = roma.rotvec_to_rotmat(axis * np.deg2rad(deg))
    R = roma.rotvec_to_rotmat(out[:, cols])
    out[:, cols] = roma.rotmat_to_rotvec(noise @ R)
    return out.to(pose.dtype)


def swing_twist(rotvec: torch.Tensor, axes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Split rotations into a twist about each joint's rest bone axis and the swing that follows.

    ``R = R_swing R_twist`` with ``R_twist`` a rotation about ``axes`` (the bone's rest direction,
    head to tail, in the same axes as the rotation vectors) and ``R_swing`` about an axis
    perpendicular to it: the swing says where the bone points, the twist how it is turned about
    itself (for an upper arm, its internal / external rotation). Differentiable everywhere except
    at a swing of exactly 180 degrees, where the split is undefined.

    Args:
        rotvec: ``(..., n, 3)`` axis-angle rotations, radians.
        axes: ``(n, 3)`` unit bone axes.

    Returns:
        ``swing (..., n, 3)`` axis-angle, radians, and ``twist (..., n)`` radians in ``(-pi, pi]``.
    """
    q = roma.rotvec_to_unitquat(rotvec)  # (..., n, 4) xyzw
    q = q * torch.where(q[..., 3:] < 0, -1.0, 1.0).to(q.dtype)  # w >= 0: twist in (-pi, pi]
    axes = axes.to(q.dtype)
    p = (q[..., :3] * axes).sum(-1, keepdim=True)
    qt = torch.cat([p * axes, q[..., 3:]], -1)
    qt = qt / qt.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    swing = roma.quat_product(q, roma.quat_conjugation(qt))
    return roma.unitquat_to_rotvec(swing), 2.0 * torch.atan2(qt[..., :3].mul(axes).sum(-1), qt[..., 3])


def compose_twist(swing: torch.Tensor, twist: torch.Tensor, axes: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`swing_twist`: ``(..., n, 3)`` swing, ``(..., n)`` twist (radians) and
    ``(n, 3)`` unit axes -> ``(..., n, 3)`` axis-angle of ``R_swing R_twist``."""
    Rt = roma.rotvec_to_rotmat(twist[..., None] * axes.to(swing.dtype))
    return roma.rotmat_to_rotvec(roma.rotvec_to_rotmat(swing) @ Rt)


def geodesic_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` axis-angle pairs -> ``(...)`` angle between the rotations, degrees."""
    return torch.rad2deg(roma.rotmat_geodesic_distance(
        roma.rotvec_to_rotmat(a.double()), roma.rotvec_to_rotmat(b.double())))
