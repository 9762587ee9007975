"""Limb depth-flip hypotheses: the classic ambiguity of monocular fitting, tried explicitly.

A bone seen from the camera projects the same (under weak perspective) when its direction ``d``
is mirrored through the plane perpendicular to the viewing ray ``r`` at its joint:
``d' = d - 2 (d . r) r``: an arm reaching towards the camera and one reaching away look alike.
The optimiser cannot cross from one to the other (the 2D error rises in between), so after
the first stages each person's best fit is copied once per flip (upper or lower bone of each arm
and leg mirrored), the copies are refitted in the same batch and the lowest energy wins.

A flip of bone ``j`` is the world rotation ``D`` taking ``d`` to ``d'``, applied to the bone:
with ``G_p`` the parent's world rotation (``G_j = G_p R_j``, the pose convention of
:mod:`smplify.body.base`), the new local rotation is ``R_j' = G_p^T D G_p R_j``.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

__all__ = ["LIMB_BONES", "limb_flip_pairs", "world_rotations", "flip_variants"]

#: (bone, child) joint-name pairs whose direction is flipped, per rig family.
LIMB_BONES = {
    "cmu_mb": (("LeftArm", "LeftForeArm"), ("LeftForeArm", "LeftHand"), ("RightArm", "RightForeArm"),
               ("RightForeArm", "RightHand"), ("LeftUpLeg", "LeftLeg"), ("LeftLeg", "LeftFoot"),
               ("RightUpLeg", "RightLeg"), ("RightLeg", "RightFoot")),
    "smpl": (("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"), ("right_shoulder", "right_elbow"),
             ("right_elbow", "right_wrist"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
             ("right_hip", "right_knee"), ("right_knee", "right_ankle")),
}


def limb_flip_pairs(body) -> list[tuple[int, int]]:
    """``(joint, child)`` index pairs of the body's limb bones (empty for an unknown rig)."""
    names = list(body.joint_names)
    for pairs in LIMB_BONES.values():
        if all(a in names and b in names for a, b in pairs):
            return [(names.index(a), names.index(b)) for a, b in pairs]
    return []


def world_rotations(body, pose: torch.Tensor, global_orient: torch.Tensor) -> torch.Tensor:
    """``(B, J, 3, 3)`` world rotation of every bone (``G_j = G_parent R_j``, ``G_0 = R(global_orient)``)."""
    R = roma.rotvec_to_rotmat(torch.cat([global_orient[:, None], pose], 1))
    parents = np.asarray(body.parents)
    G = [R[:, 0]]
    for j in range(1, R.shape[1]):
        G.append(G[int(parents[j])] @ R[:, j])
    return torch.stack(G, 1)


def _rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``(B, 3, 3)`` rotation taking unit directions ``a`` to ``b`` (identity when parallel)."""
    a = torch.nn.functional.normalize(a, dim=-1)
    b = torch.nn.functional.normalize(b, dim=-1)
    axis = torch.linalg.cross(a, b)
    s = axis.norm(dim=-1, keepdim=True)
    c = (a * b).sum(-1, keepdim=True)
    angle = torch.atan2(s, c)
    rv = torch.where(s > 1e-6, axis / s.clamp_min(1e-12) * angle, torch.zeros_like(axis))
    return roma.rotvec_to_rotmat(rv)


def flip_variants(body, params: dict, pairs: list[tuple[int, int]]) -> dict:
    """Every person's parameters plus one copy per flipped limb bone.

    Args:
        params: ``pose (P, J-1, 3)``, ``shape``, ``global_orient``, ``transl`` (camera frame).
        pairs: from :func:`limb_flip_pairs`.
    Returns:
        the same keys with ``P * (1 + len(pairs))`` rows, person-major, the unflipped copy first.
    """
    P = params["pose"].shape[0]
    V = 1 + len(pairs)
    with torch.no_grad():
        out = body(params["pose"], params["shape"], params["global_orient"], params["transl"])
        G = world_rotations(body, params["pose"], params["global_orient"])
    poses = [params["pose"]]
    parents = np.asarray(body.parents)
    for j, c in pairs:
        d = out.joints[:, c] - out.joints[:, j]
        r = torch.nn.functional.normalize(out.joints[:, j], dim=-1)
        d2 = d - 2 * (d * r).sum(-1, keepdim=True) * r
        D = _rotation_between(d, d2)
        Gp = G[:, int(parents[j])]
        Rj = roma.rotvec_to_rotmat(params["pose"][:, j - 1])
        Rn = Gp.transpose(-1, -2) @ D @ Gp @ Rj
        p = params["pose"].clone()
        p[:, j - 1] = roma.rotmat_to_rotvec(Rn)
        poses.append(p)
    pose = torch.stack(poses, 1).reshape(P * V, *params["pose"].shape[1:])
    rep = {k: v.repeat_interleave(V, 0) for k, v in params.items() if k != "pose"}
    rep["pose"] = pose
    return rep
