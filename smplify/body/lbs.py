"""Linear blend skinning for SMPL-family models, as pure batched torch functions.

The model is the one of Loper et al., "SMPL: A Skinned Multi-Person Linear Model" (SIGGRAPH Asia
2015), written from the paper:

1. shape blend shapes: ``v_shaped = v_template + shapedirs . betas``;
2. joint regression: ``J = J_regressor . v_shaped``;
3. pose blend shapes: ``v_posed = v_shaped + posedirs . vec(R_j - I, j = 1..J-1)``;
4. forward kinematics along the kinematic tree, then linear blend skinning
   ``v = sum_j w_j G_j (v_posed - J_j)`` with ``G_j`` the world transform of joint ``j``.

Every function is differentiable and works in whatever float dtype it is given. Shapes use
``B`` batch, ``V`` vertices (or any ``N`` points), ``J`` joints, ``S`` shape coefficients,
``P = 9 (J - 1)`` pose-blend features. Lengths are metres, angles radians; rotations are
converted with kornia (:func:`kornia.geometry.conversions.axis_angle_to_rotation_matrix`), never
by hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from kornia.geometry.conversions import axis_angle_to_rotation_matrix

__all__ = [
    "axis_angle_to_rotmat",
    "shape_blend",
    "regress_joints",
    "pose_features",
    "pose_blend",
    "KinematicPlan",
    "kinematic_levels",
    "forward_kinematics",
    "skin_points",
]


def axis_angle_to_rotmat(axis_angle: torch.Tensor) -> torch.Tensor:
    """Axis-angle vectors ``(..., 3)`` (radians) to rotation matrices ``(..., 3, 3)``.

    Uses kornia (finite gradients at the zero rotation, where it switches to a first-order
    formula); not roma, whose import pulls in ``torch._dynamo`` (about a second).

    >>> axis_angle_to_rotmat(torch.zeros(2, 5, 3)).shape
    torch.Size([2, 5, 3, 3])
    """
    flat = axis_angle_to_rotation_matrix(axis_angle.reshape(-1, 3))
    return flat.reshape(*axis_angle.shape[:-1], 3, 3)


def shape_blend(v_template: torch.Tensor, shapedirs: torch.Tensor, betas: torch.Tensor) -> torch.Tensor:
    """Shaped rest vertices ``v_template + shapedirs . betas``.

    Args:
        v_template: ``(N, 3)`` rest template, metres.
        shapedirs: ``(S, N, 3)`` shape blend shapes, basis first (the official files store
            ``(N, 3, S)``; loaders transpose once), metres per unit coefficient.
        betas: ``(B, S)`` shape coefficients.

    Returns:
        ``(B, N, 3)`` shaped rest vertices, metres.
    """
    s, n = shapedirs.shape[:2]
    return v_template + (betas @ shapedirs.reshape(s, n * 3)).reshape(-1, n, 3)


def regress_joints(regressor: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Joint positions as fixed linear combinations of vertices.

    Args:
        regressor: ``(J, V)`` dense regressor (each row sums to 1 in the official files).
        vertices: ``(B, V, 3)``.

    Returns:
        ``(B, J, 3)``.
    """
    return torch.einsum("jv,bvc->bjc", regressor, vertices)


def pose_features(rotmats: torch.Tensor) -> torch.Tensor:
    """SMPL's pose-blend feature: ``R_j - I`` of every non-root joint, flattened row-major.

    Args:
        rotmats: ``(B, J, 3, 3)`` local joint rotations, root first.

    Returns:
        ``(B, 9 (J - 1))``, feature ``9 (j - 1) + 3 r + c`` is ``(R_j - I)[r, c]``; zero at rest.
    """
    eye = torch.eye(3, dtype=rotmats.dtype, device=rotmats.device)
    return (rotmats[:, 1:] - eye).flatten(1)


def pose_blend(posedirs: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
    """Pose-corrective offsets ``posedirs . features``.

    Args:
        posedirs: ``(P, N, 3)`` pose blend shapes, basis first (official files: ``(N, 3, P)``),
            metres per unit feature.
        features: ``(B, P)`` from :func:`pose_features`.

    Returns:
        ``(B, N, 3)`` offsets, metres.
    """
    p, n = posedirs.shape[:2]
    return (features @ posedirs.reshape(p, n * 3)).reshape(-1, n, 3)


@dataclasses.dataclass(frozen=True)
class KinematicPlan:
    """A kinematic tree arranged for batched forward kinematics, one step per tree depth.

    Attributes:
        parents: ``(J,)`` parent indices, ``parents[0] == -1``.
        order: ``(J,)`` joints sorted by depth (root first); ``inverse`` undoes it.
        bounds: ``(start, stop)`` of each depth's block in ``order``.
        parent_pos: for each depth ``d >= 1``, the position of each joint's parent inside the
            block of depth ``d - 1``.
    """

    parents: np.ndarray | torch.Tensor
    order: np.ndarray | torch.Tensor
    inverse: np.ndarray | torch.Tensor
    bounds: tuple[tuple[int, int], ...]
    parent_pos: tuple[np.ndarray | torch.Tensor, ...]

    def to(self, device: torch.device | str) -> "KinematicPlan":
        """The same plan with its index arrays as long tensors on ``device`` (no per-call copies)."""
        def t(a):
            return torch.as_tensor(a, dtype=torch.long, device=device)

        return KinematicPlan(t(self.parents), t(self.order), t(self.inverse), self.bounds,
                             tuple(t(p) for p in self.parent_pos))


def kinematic_levels(parents: np.ndarray) -> KinematicPlan:
    """Group the joints of a kinematic tree by depth, so each depth is one batched step.

    Args:
        parents: ``(J,)`` ints, ``parents[0] == -1``, every parent before its child.

    >>> plan = kinematic_levels(np.array([-1, 0, 1, 0]))
    >>> plan.order.tolist(), plan.bounds, [p.tolist() for p in plan.parent_pos]
    ([0, 1, 3, 2], ((0, 1), (1, 3), (3, 4)), [[0, 0], [0]])
    """
    parents = np.asarray(parents, dtype=np.int64)
    depth = np.zeros(len(parents), dtype=np.int64)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    order = np.argsort(depth, kind="stable")
    bounds, parent_pos, start = [], [], 0
    for d in range(int(depth.max(initial=0)) + 1):
        block = order[start:start + int((depth == d).sum())]
        if d:
            prev = order[bounds[-1][0]:bounds[-1][1]].tolist()
            parent_pos.append(np.array([prev.index(parents[j]) for j in block], dtype=np.int64))
        bounds.append((start, start + len(block)))
        start += len(block)
    return KinematicPlan(parents, order, np.argsort(order), tuple(bounds), tuple(parent_pos))


def forward_kinematics(
    rotmats: torch.Tensor, joints_rest: torch.Tensor, plan: KinematicPlan
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pose a skeleton: world rotation and position of every joint, and its skinning transform.

    Joint ``j`` rotates by ``rotmats[:, j]`` about its own rest position, in its parent's frame;
    the root rotates about its rest position in the model frame.

    Args:
        rotmats: ``(B, J, 3, 3)`` local rotations, root first.
        joints_rest: ``(B, J, 3)`` rest joint positions, metres.
        plan: :func:`kinematic_levels` of the tree.

    Returns:
        ``(joints_posed (B, J, 3), skin_rot (B, J, 3, 3), skin_transl (B, J, 3))``, where a rest
        point ``x`` attached to joint ``j`` goes to ``skin_rot[:, j] @ x + skin_transl[:, j]``.
    """
    dev = joints_rest.device
    b, nj = joints_rest.shape[:2]
    par = torch.as_tensor(plan.parents, dtype=torch.long, device=dev)[1:]
    offsets = torch.cat([joints_rest[:, :1], joints_rest[:, 1:] - joints_rest[:, par]], dim=1)
    bottom = torch.zeros(b, nj, 1, 4, dtype=rotmats.dtype, device=dev)
    bottom[..., 3] = 1.0
    local = torch.cat([torch.cat([rotmats, offsets[..., None]], dim=-1), bottom], dim=-2)
    local = local[:, torch.as_tensor(plan.order, dtype=torch.long, device=dev)]
    blocks = [local[:, :1]]
    for (start, stop), ppos in zip(plan.bounds[1:], plan.parent_pos):
        parent = blocks[-1][:, torch.as_tensor(ppos, dtype=torch.long, device=dev)]
        blocks.append(parent @ local[:, start:stop])
    world = torch.cat(blocks, dim=1)[:, torch.as_tensor(plan.inverse, dtype=torch.long, device=dev)]
    rot_w, pos_w = world[..., :3, :3], world[..., :3, 3]
    skin_transl = pos_w - (rot_w @ joints_rest[..., None]).squeeze(-1)
    return pos_w, rot_w, skin_transl


def skin_points(
    points: torch.Tensor, weights: torch.Tensor, skin_rot: torch.Tensor, skin_transl: torch.Tensor
) -> torch.Tensor:
    """Linear blend skinning of rest points (with their pose correctives already added).

    Args:
        points: ``(B, N, 3)`` rest-frame points, metres.
        weights: ``(N, J)`` skinning weights (rows sum to 1).
        skin_rot: ``(B, J, 3, 3)`` and ``skin_transl``: ``(B, J, 3)`` from :func:`forward_kinematics`.

    Returns:
        ``(B, N, 3)`` posed points, metres.
    """
    b, j = skin_rot.shape[:2]
    mats = torch.cat([skin_rot.reshape(b, j, 9), skin_transl], dim=-1)  # (B, J, 12)
    blended = torch.matmul(weights, mats)  # (B, N, 12)
    rot = blended[..., :9].reshape(b, -1, 3, 3)
    return (rot @ points[..., None]).squeeze(-1) + blended[..., 9:]
