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
converted with roma (:func:`roma.rotvec_to_rotmat`), never by hand.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

__all__ = [
    "axis_angle_to_rotmat",
    "shape_blend",
    "regress_joints",
    "pose_features",
    "pose_blend",
    "kinematic_levels",
    "forward_kinematics",
    "skin_points",
]


def axis_angle_to_rotmat(axis_angle: torch.Tensor) -> torch.Tensor:
    """Axis-angle vectors ``(..., 3)`` (radians) to rotation matrices ``(..., 3, 3)``.

    Gradients are finite at the zero rotation (roma switches to a first-order formula there).

    >>> axis_angle_to_rotmat(torch.zeros(2, 3)).shape
    torch.Size([2, 3, 3])
    """
    return roma.rotvec_to_rotmat(axis_angle)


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


def kinematic_levels(parents: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Group the joints of a kinematic tree by depth, so each depth is one batched step.

    Args:
        parents: ``(J,)`` ints, ``parents[0] == -1``, every parent before its child.

    Returns:
        For depths ``1, 2, ...``: ``(joint indices, their parents)``, each an int64 array.

    >>> [(j.tolist(), p.tolist()) for j, p in kinematic_levels(np.array([-1, 0, 1, 0]))]
    [([1, 3], [0, 0]), ([2], [1])]
    """
    parents = np.asarray(parents, dtype=np.int64)
    depth = np.zeros(len(parents), dtype=np.int64)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    levels = []
    for d in range(1, int(depth.max(initial=0)) + 1):
        idx = np.nonzero(depth == d)[0]
        levels.append((idx, parents[idx]))
    return levels


def forward_kinematics(
    rotmats: torch.Tensor,
    joints_rest: torch.Tensor,
    levels: list[tuple[np.ndarray, np.ndarray]] | list[tuple[torch.Tensor, torch.Tensor]],
    parents: np.ndarray | torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pose a skeleton: world rotation and position of every joint, and its skinning transform.

    Joint ``j`` rotates by ``rotmats[:, j]`` about its own rest position, in its parent's frame;
    the root rotates about its rest position in the model frame.

    Args:
        rotmats: ``(B, J, 3, 3)`` local rotations, root first.
        joints_rest: ``(B, J, 3)`` rest joint positions, metres.
        levels: :func:`kinematic_levels` of ``parents`` (indices as arrays or long tensors).
        parents: ``(J,)`` parent indices, ``parents[0] == -1``.

    Returns:
        ``(joints_posed (B, J, 3), skin_rot (B, J, 3, 3), skin_transl (B, J, 3))``, where a rest
        point ``x`` attached to joint ``j`` goes to ``skin_rot[:, j] @ x + skin_transl[:, j]``.
    """
    par = torch.as_tensor(parents, dtype=torch.long, device=joints_rest.device)[1:]
    offsets = torch.cat([joints_rest[:, :1], joints_rest[:, 1:] - joints_rest[:, par]], dim=1)
    rot_w = rotmats
    pos_w = offsets
    for idx, pidx in levels:
        idx_t = torch.as_tensor(idx, dtype=torch.long, device=rotmats.device)
        pidx_t = torch.as_tensor(pidx, dtype=torch.long, device=rotmats.device)
        rp = rot_w[:, pidx_t]
        new_rot = rp @ rotmats[:, idx_t]
        new_pos = (rp @ offsets[:, idx_t, :, None]).squeeze(-1) + pos_w[:, pidx_t]
        rot_w = rot_w.index_copy(1, idx_t, new_rot)
        pos_w = pos_w.index_copy(1, idx_t, new_pos)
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
