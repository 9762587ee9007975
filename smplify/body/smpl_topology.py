"""Facts about the SMPL-family rigs and meshes: joint names, trees, landmark vertices, parts.

Joint order is the order of the official model files (SMPL: 24 joints, SMPL+H: 52, SMPL-X: 55).
The 22 body joints are shared; SMPL ends with ``left_hand``/``right_hand`` (knuckles), SMPL+H with
15 finger joints per hand (index, middle, pinky, ring, thumb; 1 = base), SMPL-X puts ``jaw`` and
the eyeballs before the same 30 finger joints.

Landmark vertices are well-known indices into the official meshes (SMPL and SMPL+H share the
6,890-vertex topology; SMPL-X has 10,475 vertices). They apply only when the loaded mesh has
the official vertex count of its kind; otherwise those keypoints are reported invalid. They
could not be checked against a real model file here (none may be shipped): the unit tests check
the plumbing on generated models.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BODY_JOINTS",
    "joint_names_for",
    "official_parents",
    "OFFICIAL_VERTEX_COUNT",
    "LANDMARK_VERTICES",
    "PART_NAMES",
    "joint_part",
    "landmark_part",
    "KEYPOINT_JOINTS",
    "KEYPOINT_MIDPOINTS",
]

BODY_JOINTS = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist",
)
_BODY_PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def _hand(side: str) -> tuple[str, ...]:
    return tuple(f"{side}_{finger}{i}" for finger in _FINGERS for i in (1, 2, 3))


def joint_names_for(kind: str) -> tuple[str, ...]:
    """Joint names of ``kind`` (``"smpl"``, ``"smplh"`` or ``"smplx"``) in file order."""
    if kind == "smpl":
        return BODY_JOINTS + ("left_hand", "right_hand")
    if kind == "smplh":
        return BODY_JOINTS + _hand("left") + _hand("right")
    if kind == "smplx":
        return BODY_JOINTS + ("jaw", "left_eye_smplhf", "right_eye_smplhf") + _hand("left") + _hand("right")
    raise ValueError(f"unknown SMPL-family kind {kind!r}")


def official_parents(kind: str) -> np.ndarray:
    """The kinematic tree of the official files of ``kind``: ``(J,)`` int64, ``[-1, 0, 0, ...]``."""
    parents = list(_BODY_PARENTS)
    if kind == "smpl":
        parents += [20, 21]
    else:
        if kind == "smplx":
            parents += [15, 15, 15]  # jaw and both eyeballs hang from the head
        for wrist in (20, 21):
            for _ in _FINGERS:
                base = len(parents)
                parents += [wrist, base, base + 1]
    return np.asarray(parents, dtype=np.int64)


JOINT_COUNT = {"smpl": 24, "smplh": 52, "smplx": 55}
OFFICIAL_VERTEX_COUNT = {"smpl": 6890, "smplh": 6890, "smplx": 10475}

# Landmark vertex indices per topology: face points and feet (OpenPose BODY-25 / COCO-WholeBody
# foot points) and fingertips (the 4th point of each OpenPose hand finger).
_SMPL_MESH = {
    "nose": 332, "right_eye": 6260, "left_eye": 2800, "right_ear": 4071, "left_ear": 583,
    "left_big_toe": 3216, "left_small_toe": 3226, "left_heel": 3387,
    "right_big_toe": 6617, "right_small_toe": 6624, "right_heel": 6787,
    "left_thumb4": 2746, "left_index4": 2319, "left_middle4": 2445, "left_ring4": 2556,
    "left_pinky4": 2673, "right_thumb4": 6191, "right_index4": 5782, "right_middle4": 5905,
    "right_ring4": 6016, "right_pinky4": 6133,
}
_SMPLX_MESH = {
    "nose": 9120, "right_eye": 9929, "left_eye": 9448, "right_ear": 616, "left_ear": 6,
    "left_big_toe": 5770, "left_small_toe": 5780, "left_heel": 8846,
    "right_big_toe": 8463, "right_small_toe": 8474, "right_heel": 8635,
    "left_thumb4": 5361, "left_index4": 4933, "left_middle4": 5058, "left_ring4": 5169,
    "left_pinky4": 5286, "right_thumb4": 8079, "right_index4": 7669, "right_middle4": 7794,
    "right_ring4": 7905, "right_pinky4": 8022,
}
LANDMARK_VERTICES = {"smpl": _SMPL_MESH, "smplh": _SMPL_MESH, "smplx": _SMPLX_MESH}

# Keypoint name -> model joint, where the keypoint is a joint centre. The H36M torso/head points
# are the nearest SMPL joints (spine2 ~ H36M spine, neck ~ thorax, head ~ neck/nose); this is an
# approximation of a few cm, not H36M's own joint regressor.
KEYPOINT_JOINTS = {
    **{f"{s}_{j}": f"{s}_{j}" for s in ("left", "right")
       for j in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")},
    **{f"{s}_hand_root": f"{s}_wrist" for s in ("left", "right")},
    **{f"{s}_{finger}{i}": f"{s}_{finger}{i}" for s in ("left", "right") for finger in _FINGERS
       for i in (1, 2, 3)},
    "pelvis": "pelvis", "spine": "spine2", "thorax": "neck", "neck_nose": "head",
}
# Keypoint name -> the two joints it is the midpoint of (OpenPose neck and mid-hip).
KEYPOINT_MIDPOINTS = {
    "neck": ("left_shoulder", "right_shoulder"),
    "mid_hip": ("left_hip", "right_hip"),
}

# The same part vocabulary as the anny adapter, so capsules and rendering share one set of names.
PART_NAMES = (
    "pelvis", "abdomen", "chest", "neck", "head",
    "left_shoulder", "left_upper_arm", "left_forearm", "left_hand",
    "right_shoulder", "right_upper_arm", "right_forearm", "right_hand",
    "left_thigh", "left_shin", "left_foot", "right_thigh", "right_shin", "right_foot",
)
_CENTRAL_PART = {"pelvis": "pelvis", "spine1": "abdomen", "spine2": "abdomen", "spine3": "chest",
                 "neck": "neck", "head": "head", "jaw": "head"}
_SIDED_PART = {"collar": "shoulder", "shoulder": "upper_arm", "elbow": "forearm", "wrist": "hand",
               "hand": "hand", "hip": "thigh", "knee": "shin", "ankle": "foot", "foot": "foot"}


def joint_part(joint: str) -> str:
    """The body part (one of :data:`PART_NAMES`) whose vertices follow ``joint``'s bone.

    In SMPL a joint's rotation moves the segment below it, so the vertices weighted mostly to
    ``left_shoulder`` are the left upper arm, to ``left_elbow`` the forearm, to ``left_collar``
    the shoulder, and so on; ``spine1``/``spine2`` carry the abdomen, ``spine3`` the chest.
    """
    if joint in _CENTRAL_PART:
        return _CENTRAL_PART[joint]
    for side in ("left", "right"):
        if joint.startswith(side + "_"):
            rest = joint[len(side) + 1:]
            if rest == "eye_smplhf":
                return "head"
            if rest in _SIDED_PART:
                return f"{side}_{_SIDED_PART[rest]}"
            if rest.rstrip("123") in _FINGERS:
                return f"{side}_hand"
    raise ValueError(f"no body part for joint {joint!r}")


def landmark_part(name: str) -> str | None:
    """The part a landmark vertex must lie on (its heaviest joint's part), or ``None`` if unknown.

    Used to check the landmark tables on the file actually loaded: a nose vertex that skins with
    the foot means a different topology, and the point is then reported invalid.
    """
    if name in ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "head_top"):
        return "head"
    for side in ("left", "right"):
        rest = name[len(side) + 1:] if name.startswith(side + "_") else None
        if rest in ("big_toe", "small_toe", "heel"):
            return f"{side}_foot"
        if rest is not None and rest.endswith("4") and rest[:-1] in _FINGERS:
            return f"{side}_hand"
    return None
