"""Retarget the skeleton-agnostic corpus onto a body model's rig.

The corpus stores, per cmu_mb bone, the global rotation ``G_T`` relative to the canonical T-pose
(:mod:`smplify.priors.corpus`). For a target bone with rest direction ``e`` (head to tail, model
frame) and T-pose direction ``t`` of the cmu_mb bone it follows, let ``B`` be the smallest
rotation with ``B e = t``; the target bone's global rotation relative to *its own* rest pose is
``G = G_T B``, so its posed direction ``G e = G_T t`` is the mocap bone's posed direction,
whatever the rest pose (anny's A-pose, SMPL's T-pose). The per-joint pose is then
``L_c = G_parent^T G_c``: each joint's rotation relative to rest, expressed in the model-frame
axes carried by its parent (the :mod:`smplify.body.base` convention), and ``global_orient`` is
the root's ``G``.

Direction matching is right where two rigs' bones join the same anatomical points (the limbs).
The clavicles do not (:data:`~smplify.priors.mocap.REST_RELATIVE_BONES`): CMU's runs from its
thorax joint to the shoulder, 8-26 degrees above horizontal at rest, anny's from the sternum
outwards, 10 degrees below, so matching directions raised anny's clavicles by about 30 degrees
(its shoulders 7 cm high in every pose). They are kept rest-relative instead: each rig's rest
clavicle stands for the mocap skeleton's rest one (``B = I``).

Rigs: anny ``cmu_mb`` (its bone names are the corpus's), and SMPL's 24-joint tree
(:data:`SMPL_TO_CMU_MB`) from a user's model file through any :class:`~smplify.body.base.BodyModel`.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

from smplify.errors import ConfigError
from smplify.priors.mocap import CMU_MB_BONES, REST_RELATIVE_BONES, T_POSE_DIRECTIONS

__all__ = [
    "SMPL_JOINTS", "SMPL_TO_CMU_MB", "RIGID_CMU_BONES", "rest_directions", "retarget_global",
    "global_to_local",
    "retarget", "rest_skeleton_of", "retarget_corpus",
]

#: SMPL's 24 joints in its order (``+x`` is the body's left, like the model frame).
SMPL_JOINTS = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)
#: SMPL joint -> the cmu_mb bone whose orientation it takes (a joint rotates the segment to
#: its child). SMPL's single neck segment spans cmu_mb's Neck + Neck1; it follows Neck1.
SMPL_TO_CMU_MB = {
    "pelvis": "Hips", "spine1": "LowerBack", "spine2": "Spine", "spine3": "Spine1",
    "neck": "Neck1", "head": "Head",
}
for _s, _S in (("left", "Left"), ("right", "Right")):
    SMPL_TO_CMU_MB.update({
        f"{_s}_hip": f"{_S}UpLeg", f"{_s}_knee": f"{_S}Leg", f"{_s}_ankle": f"{_S}Foot",
        f"{_s}_foot": f"{_S}ToeBase", f"{_s}_collar": f"{_S}Shoulder",
        f"{_s}_shoulder": f"{_S}Arm", f"{_s}_elbow": f"{_S}ForeArm", f"{_s}_wrist": f"{_S}Hand",
        f"{_s}_hand": f"{_S}FingerBase",
    })
#: cmu_mb bones with no degree of freedom in CMU's skeletons: they follow their parent rigidly
#: (local rotation 0) on every target, so a prior that leaves them out stays consistent
RIGID_CMU_BONES = ("LHipJoint", "RHipJoint")
#: for a bone with several children, the one its direction points to
_MAIN_CHILD = {"Hips": "LowerBack", "Spine1": "Neck", "LeftHand": "LeftFingerBase",
               "RightHand": "RightFingerBase", "pelvis": "spine1", "spine3": "neck"}


def rest_directions(joint_names, parents, heads: np.ndarray,
                    tails: np.ndarray | None = None) -> np.ndarray:
    """``(J, 3)`` unit rest direction of each joint's bone, model frame.

    From ``tails - heads`` when tails are given, else from the head to the main child's head; a
    leaf (or a zero-length bone) takes its parent's direction. The root points up.
    """
    heads = np.asarray(heads, dtype=np.float64)
    names = list(joint_names)
    out = np.zeros_like(heads)
    out[0] = (0.0, 1.0, 0.0)
    for j in range(1, len(names)):
        v = None
        if tails is not None:
            v = np.asarray(tails[j], dtype=np.float64) - heads[j]
        else:
            kids = [c for c in range(len(names)) if parents[c] == j]
            want = _MAIN_CHILD.get(names[j])
            kids.sort(key=lambda c: names[c] != want)
            if kids:
                v = heads[kids[0]] - heads[j]
        if v is None or np.linalg.norm(v) < 1e-6:
            out[j] = out[parents[j]]
        else:
            out[j] = v / np.linalg.norm(v)
    return out


def _min_rotation(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``(J, 3)`` unit vectors -> ``(J, 3, 3)`` smallest rotations with ``R a = b``, float64."""
    from smplify.priors.corpus import _min_rotation as mr

    return torch.as_tensor(mr(a.numpy(), b.numpy()))


def retarget_global(rot_t: torch.Tensor, cmu_bones, rest_dirs: np.ndarray) -> torch.Tensor:
    """Global rotations of the target joints relative to their rest pose.

    Args:
        rot_t: ``(N, 31, 3, 3)`` T-pose-relative global rotations per cmu_mb bone.
        cmu_bones: ``J`` cmu_mb bone name followed by each target joint (the root first).
        rest_dirs: ``(J, 3)`` target rest directions (:func:`rest_directions`).

    Returns:
        ``(N, J, 3, 3)``; the root's is ``G_T`` of ``Hips`` unchanged, and so is that of a joint
        following one of :data:`~smplify.priors.mocap.REST_RELATIVE_BONES` (its rest maps onto
        the mocap skeleton's rest).
    """
    idx = [CMU_MB_BONES.index(b) for b in cmu_bones]
    t = torch.as_tensor(np.stack([T_POSE_DIRECTIONS[b] for b in cmu_bones]))
    B = _min_rotation(torch.as_tensor(rest_dirs, dtype=torch.float64), t).to(rot_t)
    B[0] = torch.eye(3, dtype=rot_t.dtype)
    for j, b in enumerate(cmu_bones):  # kept rest-relative in the corpus: rest maps onto rest
        if b in REST_RELATIVE_BONES:
            B[j] = torch.eye(3, dtype=rot_t.dtype)
    return rot_t[:, idx] @ B


def global_to_local(glob: torch.Tensor, parents) -> torch.Tensor:
    """``(N, J, 3, 3)`` global rotations -> ``(N, J, 3, 3)`` per-joint ``G_parent^T G``
    (the root's stays global)."""
    par = torch.as_tensor(np.array(parents)[1:], dtype=torch.long)
    local = glob.clone()
    local[:, 1:] = glob[:, par].transpose(-1, -2) @ glob[:, 1:]
    return local


def retarget(rot_aa: np.ndarray, joint_names, parents, rest_dirs: np.ndarray,
             name_map: dict[str, str] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Corpus rows -> a rig's pose.

    Args:
        rot_aa: ``(N, 31, 3)`` T-pose-relative global axis-angle per cmu_mb bone (the corpus).
        joint_names, parents: the target rig (``J`` joints, root first).
        rest_dirs: ``(J, 3)`` its rest bone directions, model frame.
        name_map: target joint name -> cmu_mb bone (identity for anny's cmu_mb). A joint absent
            from the map, or mapped to a bone of :data:`RIGID_CMU_BONES`, follows its parent
            rigidly (its pose is 0).

    Returns:
        ``pose (N, J-1, 3)`` and ``global_orient (N, 3)``, float32 axis-angle, radians.
    """
    names = list(joint_names)
    name_map = name_map or {n: n for n in names}
    cmu = []
    for j, n in enumerate(names):
        b = name_map.get(n)
        if b is None:
            if j == 0:
                raise ConfigError(f"the root joint {n!r} has no cmu_mb counterpart in name_map")
            b = cmu[parents[j]]
        cmu.append(b)
    rot = roma.rotvec_to_rotmat(torch.as_tensor(rot_aa, dtype=torch.float64))
    glob = retarget_global(rot, cmu, rest_dirs)
    # a joint that follows its parent's bone keeps its parent's rotation
    for j, n in enumerate(names):
        if j and (name_map.get(n) is None or name_map[n] in RIGID_CMU_BONES):
            glob[:, j] = glob[:, parents[j]]
    local = global_to_local(glob, parents)
    aa = roma.rotmat_to_rotvec(local).float().numpy()
    return aa[:, 1:], aa[:, 0]


def rest_skeleton_of(body) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray | None]:
    """``(joint_names, parents, heads (J, 3), tails (J, 3) or None)`` of a BodyModel at rest
    (default shape, model frame). Tails come from ``body.rest_bone_tails(shape)`` when it has one."""
    params = body.zero_params(1)
    with torch.no_grad():
        out = body(params["pose"], params["shape"], params["global_orient"], params["transl"])
        heads = out.joints[0].double().cpu().numpy()
        tails = None
        if hasattr(body, "rest_bone_tails"):
            tails = body.rest_bone_tails(params["shape"])[0].double().cpu().numpy()
    return tuple(body.joint_names), np.asarray(body.parents), heads, tails


def retarget_corpus(body, split: str = "test", name_map: dict[str, str] | None = None):
    """Retarget the shipped skeleton-agnostic corpus onto ``body`` (any BodyModel).

    ``name_map`` defaults to the identity for anny (cmu_mb) and :data:`SMPL_TO_CMU_MB` for a
    model whose joint names are SMPL's (SMPL+H / SMPL-X finger, jaw and eye joints stay at 0).
    Returns ``(pose (N, J-1, 3), global_orient (N, 3))``.
    """
    from smplify.priors.corpus import load_raw_corpus

    names, parents, heads, tails = rest_skeleton_of(body)
    if name_map is None:
        if set(SMPL_JOINTS[:22]) <= set(names):  # SMPL, SMPL+H, SMPL-X bodies
            name_map = SMPL_TO_CMU_MB
        elif set(names) <= set(CMU_MB_BONES):
            name_map = {n: n for n in names}
        else:
            raise ConfigError(f"body model {getattr(body, 'name', '?')!r}: its joints are neither "
                              "cmu_mb's nor SMPL's; pass name_map={joint: cmu_mb bone}")
    dirs = rest_directions(names, parents, heads, tails)
    data = load_raw_corpus(split)
    return retarget(data["rot"], names, parents, dirs, name_map)
