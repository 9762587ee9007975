"""A discrete search around a registration's best body: joints turned by fixed angles, scored,
the better ones kept.

Gradient descent on a closest-point energy stops in the nearest basin: a head pitched back
where the scan's is bowed, a forearm twisted half a turn, a foot turned out. Those parts hold
most of the mesh's vertices (anny: head a third, hands a quarter, feet a sixth), so one wrong
basin costs centimetres of vertex error. Each joint of :data:`SEARCH_JOINTS` is turned by
``+-angle`` about each axis of its own frame (six variants a joint, every variant one body of a
batch), all are scored at the stage's energy without refitting (their correspondences their
own), every joint takes its best variant if it beats the body as it is, and the combination
replaces the body when it scores lower still.
"""

from __future__ import annotations

import math

import roma
import torch

from smplify.fitting.core import stage_energy
from smplify.fitting.search import ranked

__all__ = ["SEARCH_JOINTS", "joint_variants", "perturb_search"]

#: the joints searched (anny's cmu_mb rig names; the SMPL family's are mapped by name below)
SEARCH_JOINTS = ("Neck1", "Head", "LeftArm", "RightArm", "LeftForeArm", "RightForeArm", "LeftHand", "RightHand",
                 "LeftUpLeg", "RightUpLeg", "LeftFoot", "RightFoot")
_SMPL = {"Neck1": "neck", "Head": "head", "LeftArm": "left_shoulder", "RightArm": "right_shoulder",
         "LeftForeArm": "left_elbow", "RightForeArm": "right_elbow", "LeftHand": "left_wrist",
         "RightHand": "right_wrist", "LeftUpLeg": "left_hip", "RightUpLeg": "right_hip", "LeftFoot": "left_ankle",
         "RightFoot": "right_ankle"}


def _joints(body) -> list[int]:
    names = list(body.joint_names)
    out = []
    for n in SEARCH_JOINTS:
        n = n if n in names else _SMPL.get(n, "")
        if n in names and names.index(n) > 0:
            out.append(names.index(n) - 1)  # pose rows leave out the root
    return out


def joint_variants(pose: torch.Tensor, joints: list[int], angle_deg: float) -> torch.Tensor:
    """``(len(joints) * 6, J-1, 3)``: ``pose`` ``(J-1, 3)`` with one joint turned by ``+-angle``
    about one axis of its frame (``R_j' = R_j R_axis``), joint-major."""
    a = math.radians(angle_deg)
    turns = roma.rotvec_to_rotmat(torch.tensor([[s * a if k == i else 0.0 for k in range(3)]
                                                for i in range(3) for s in (1.0, -1.0)], dtype=pose.dtype))  # (6, 3, 3)
    R = roma.rotvec_to_rotmat(pose)
    out = pose[None].repeat(len(joints) * 6, 1, 1)
    for n, j in enumerate(joints):
        out[n * 6:(n + 1) * 6, j] = roma.rotmat_to_rotvec(R[j][None] @ turns)
    return out


def perturb_search(body, prob, stage_cfg, fitcfg, priors, angle_deg: float = 30.0):
    """``(problem, improved)``: the first unit of ``prob`` (one frame) after the search (see
    the module doc) at the weights of ``stage_cfg`` (a :class:`~smplify.fitting.config.StageConfig`;
    ``prob`` already holds its round rows)."""
    joints = _joints(body)
    one = prob.take(torch.zeros(1, dtype=torch.long), {k: v[:1] for k, v in prob.init.items()})
    if not joints:
        return one, False
    p = one.init
    e0 = float(ranked(stage_energy(body, one, fitcfg, priors, stage_cfg))[0])
    var = joint_variants(p["pose"][0], joints, angle_deg)
    V = len(var)
    init = {"pose": var, **{k: p[k].expand(V, *p[k].shape[1:]).clone() for k in ("shape", "global_orient", "transl")}}
    cand = one.take(torch.zeros(V, dtype=torch.long), init)
    e = ranked(stage_energy(body, cand, fitcfg, priors, stage_cfg)).view(len(joints), 6)
    best, arg = e.min(1)
    pose = p["pose"].clone()
    better = best < e0
    if not bool(better.any()):
        return one, False
    for n in torch.nonzero(better).flatten().tolist():
        pose[0, joints[n]] = var[n * 6 + int(arg[n]), joints[n]]
    combo = one.with_init({**p, "pose": pose})
    e_combo = float(ranked(stage_energy(body, combo, fitcfg, priors, stage_cfg))[0])
    if e_combo < e0:
        return combo, True
    # the joints' gains do not add up: the single best variant
    k = int(torch.argmin(e.flatten()))
    return one.with_init({**p, "pose": var[k:k + 1].clone()}), True
