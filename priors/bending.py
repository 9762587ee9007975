"""Bending prior: elbows and knees must not bend the unnatural way (SMPLify's E_alpha).

Bogo et al. 2016 (SMPLify, eq. 4 and its text) penalise ``sum_i exp(theta_i)`` over elbows and
knees, where ``theta_i`` is the joint's rotation about its bending axis, signed so that natural
flexion is negative. We write the same term with the flexion ``phi`` (natural flexion positive):

    E(pose) = sum_{elbows, knees} exp(-sharpness * phi),   phi in (-pi, pi],

where ``phi`` is the *anatomical* flexion: the joint's twist angle about its bending axis (the
swing-twist decomposition of the pose rotation) plus the rig's rest flexion, so that ``phi = 0``
is a straight limb whatever the rig's rest pose (anny's rest A-pose has the elbows bent). A
hyper-extended joint (``phi < 0``) costs up to ``exp(sharpness * pi)``, a straight one 1 and a
naturally bent one less. ``phi`` is an angle (wrapped to ``(-pi, pi]``), so the energy is bounded
and finite for any input, e.g. rotation vectors of length ``10 * pi`` or ``1e3``.
The axes and signs come from the rig (:mod:`smplify.priors.rig_axes`).
"""

from __future__ import annotations

import math

import numpy as np
import roma
import torch

from smplify.errors import check_shape
from smplify.priors.rig_axes import HingeAxis, derive_hinge_axes

__all__ = ["BendingPrior", "twist_angle"]


def twist_angle(rotvec: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """Signed twist angle of rotations about a unit axis (swing-twist decomposition).

    Args:
        rotvec: ``(..., 3)`` axis-angle rotations, radians.
        axis: ``(..., 3)`` unit axes (broadcast against ``rotvec``).

    Returns:
        ``(...)`` twist angle about ``axis`` in ``[-pi, pi]``, radians.
    """
    q = roma.rotvec_to_unitquat(rotvec)  # (..., 4) xyzw
    # q and -q are the same rotation: take w >= 0 so the twist lies in [-pi, pi].
    q = torch.where(q[..., 3:] < 0, -q, q)
    return 2.0 * torch.atan2((q[..., :3] * axis).sum(-1), q[..., 3])


class BendingPrior(torch.nn.Module):
    """SMPLify's elbow/knee bending prior for any :class:`~smplify.body.base.BodyModel`.

    Args:
        body: the body model; its four hinge axes are derived once from its rest pose.
        sharpness: ``s`` in ``exp(-s * phi)``; 1 is SMPLify's.
        axes: precomputed :func:`~smplify.priors.rig_axes.derive_hinge_axes` output (optional).

    Call it with ``pose`` ``(B, J-1, 3)`` (axis-angle per non-root joint, radians) to get the
    energy ``(B,)``.
    """

    def __init__(self, body, *, sharpness: float = 1.0,
                 axes: tuple[HingeAxis, ...] | None = None) -> None:
        super().__init__()
        self.axes = axes if axes is not None else derive_hinge_axes(body)
        self.sharpness = float(sharpness)
        self.num_pose_joints = body.num_pose_joints
        self.hinge_names = tuple(a.hinge for a in self.axes)
        self.register_buffer("pose_rows", torch.tensor([a.joint_index - 1 for a in self.axes]))
        axis = np.stack([a.axis_param for a in self.axes])
        self.register_buffer("axis_param", torch.as_tensor(axis, dtype=torch.float32))
        self.register_buffer("rest_flexion",
                             torch.tensor([a.rest_flexion for a in self.axes], dtype=torch.float32))

    def flexion(self, pose: torch.Tensor) -> torch.Tensor:
        """Anatomical flexion of the four hinges.

        Args:
            pose: ``(B, J-1, 3)`` axis-angle, radians.

        Returns:
            ``(B, 4)`` flexion in ``(-pi, pi]``, radians, hinges in :attr:`hinge_names` order
            (0 = straight, > 0 natural bend, < 0 hyper-extended / bent backwards).
        """
        check_shape("pose", tuple(pose.shape), (None, self.num_pose_joints, 3))
        r = pose[:, self.pose_rows]
        phi = twist_angle(r, self.axis_param.to(r.dtype)) + self.rest_flexion.to(r.dtype)
        # Wrap to (-pi, pi]: a joint folded past pi the natural way is hyper-extended.
        return torch.remainder(phi + math.pi, 2 * math.pi) - math.pi

    def forward(self, pose: torch.Tensor) -> torch.Tensor:
        """Energy ``sum_hinges exp(-sharpness * flexion)``: ``(B, J-1, 3)`` -> ``(B,)``."""
        check_shape("pose", tuple(pose.shape), (None, self.num_pose_joints, 3))
        return _BendingEnergy.apply(pose, self.pose_rows, self.axis_param.to(pose.dtype),
                                    self.rest_flexion.to(pose.dtype), self.sharpness)


class _BendingEnergy(torch.autograd.Function):
    """:meth:`BendingPrior.forward` as one autograd node (the fit evaluates it about a hundred
    times; autograd through :func:`twist_angle` is about 60 small operations, this backward 12).

    With ``r`` a hinge's rotation vector, ``t = |r|`` and ``a`` its axis, the twist is
    ``2 atan2(y, x)`` with ``y = k (r . a)``, ``k = sin(t/2) / t``, ``x = cos(t/2)`` (the
    quaternion's sign does not matter after wrapping: it moves the twist by 2 pi), so
    ``d twist / dr = 2 [x (k'/t (r . a) r + k a) + y k/2 r] / (x^2 + y^2)``.
    """

    @staticmethod
    def forward(ctx, pose, rows, axis, rest, sharpness):
        r = pose[:, rows]                                          # (B, H, 3)
        t2 = (r * r).sum(-1)
        small = t2 < 1e-6
        t = t2.sqrt()
        ts = torch.where(small, torch.ones_like(t), t)
        k = torch.where(small, 0.5 - t2 / 48.0, torch.sin(0.5 * t) / ts)
        x = torch.cos(0.5 * t)
        ra = (r * axis).sum(-1)
        y = k * ra
        phi = 2.0 * torch.atan2(y, x) + rest
        e = torch.exp(-sharpness * (torch.remainder(phi + math.pi, 2 * math.pi) - math.pi))
        kp = torch.where(small, t2 / 960.0 - 1.0 / 24.0, (0.5 * t * x - k * t) / (ts * ts * ts))  # k'/t
        ctx.save_for_backward(r, rows, axis, x, y, k, kp, ra, e)
        ctx.sharpness = sharpness
        ctx.pose_shape = pose.shape
        return e.sum(-1)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gE):
        r, rows, axis, x, y, k, kp, ra, e = ctx.saved_tensors
        coef = (-2.0 * ctx.sharpness) * e * gE[:, None] / (x * x + y * y).clamp_min(1e-12)  # (B, H)
        gr = coef.unsqueeze(-1) * ((x * kp * ra + 0.5 * y * k).unsqueeze(-1) * r + (x * k).unsqueeze(-1) * axis)
        g = torch.zeros(ctx.pose_shape, dtype=gr.dtype, device=gr.device)
        g.index_add_(1, rows, gr)
        return g, None, None, None, None
