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

__all__ = ["LIMB_BONES", "limb_flip_pairs", "limb_chains", "world_rotations", "flip_variants",
           "flip_combinations"]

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


def limb_chains(body) -> list[tuple[int, int, int]]:
    """``(upper, lower, end)`` joint indices of the four limbs (shoulder, elbow, wrist / hip,
    knee, ankle), from :data:`LIMB_BONES` (empty for an unknown rig)."""
    pairs = limb_flip_pairs(body)
    return [(pairs[i][0], pairs[i][1], pairs[i + 1][1]) for i in range(0, len(pairs), 2)
            if pairs[i][1] == pairs[i + 1][0]]


def _mirror(d: torch.Tensor, at: torch.Tensor) -> torch.Tensor:
    """``d`` mirrored through the plane perpendicular to the viewing ray through ``at``."""
    r = torch.nn.functional.normalize(at, dim=-1)
    return d - 2 * (d * r).sum(-1, keepdim=True) * r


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
        D = _rotation_between(d, _mirror(d, out.joints[:, j]))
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


def flip_combinations(body, params: dict, chains: list[tuple[int, int, int]]) -> dict:
    """Every combination of limb depth flips: ``4 ** len(chains)`` copies of each person.

    Per limb there are 4 variants: unchanged, upper bone mirrored, lower bone mirrored, both
    (the mirror keeps each bone's projection, see the module docstring). Unlike
    :func:`flip_variants`, a flip of the upper bone keeps the lower bone's world direction, so
    the hand / foot stays where it was in the image: every variant reprojects like the input
    (exactly under weak perspective). The limbs are separate subtrees, so their variants
    combine freely. This is the classic enumeration of monocular depth ambiguities (Taylor,
    CVPR 2000; Lee & Chen 1985), done on the body model's own bones.

    Args:
        params: ``pose (P, J-1, 3)``, ``shape``, ``global_orient``, ``transl`` (camera frame).
        chains: from :func:`limb_chains`.
    Returns:
        the same keys with ``P * 4 ** len(chains)`` rows, person-major; within a person the
        variant index is ``sum_l v_l * 4 ** l`` (``v_l`` = 0 none, 1 upper, 2 lower, 3 both),
        so row 0 of each person is the input.
    """
    P, L = params["pose"].shape[0], len(chains)
    parents = np.asarray(body.parents)
    with torch.no_grad():
        J = body(params["pose"], params["shape"], params["global_orient"], params["transl"]).joints
        G = world_rotations(body, params["pose"], params["global_orient"])
        R = roma.rotvec_to_rotmat(params["pose"])
    eye = torch.eye(3).expand(P, 3, 3)
    per_limb = []  # per limb: (4, P, 3) new local rotvecs of the upper and lower bone
    for u, lo, e in chains:
        d1, d2 = J[:, lo] - J[:, u], J[:, e] - J[:, lo]
        Gp, Gu = G[:, int(parents[u])], G[:, u]
        ups, lows = [], []
        for v in range(4):
            fu, fl = v in (1, 3), v in (2, 3)
            D1 = _rotation_between(d1, _mirror(d1, J[:, u])) if fu else eye
            Gu2 = D1 @ Gu
            elbow = J[:, u] + (D1 @ d1[..., None])[..., 0]
            d2t = _mirror(d2, elbow) if fl else d2
            D2 = _rotation_between((D1 @ d2[..., None])[..., 0], d2t)
            ups.append(roma.rotmat_to_rotvec(Gp.transpose(-1, -2) @ D1 @ Gp @ R[:, u - 1]))
            lows.append(roma.rotmat_to_rotvec(Gu2.transpose(-1, -2) @ D2 @ Gu2 @ R[:, lo - 1]))
        per_limb.append((torch.stack(ups), torch.stack(lows)))
    C = 4 ** L
    pose = params["pose"][:, None].repeat(1, C, 1, 1)                  # (P, C, J-1, 3)
    combo = torch.arange(C)
    for l_, ((u, lo, _), (ups, lows)) in enumerate(zip(chains, per_limb)):
        v = (combo // 4 ** l_) % 4                                     # (C,)
        pose[:, :, u - 1] = ups[v].transpose(0, 1)
        pose[:, :, lo - 1] = lows[v].transpose(0, 1)
    out = {k: v.repeat_interleave(C, 0) for k, v in params.items() if k != "pose"}
    out["pose"] = pose.reshape(P * C, *params["pose"].shape[1:])
    return out
