"""The skeleton-agnostic motion clip that every mocap reader returns, and the cmu_mb bone set.

A :class:`MocapClip` stores, per frame and per bone, the bone's *global rotation relative to the
rest pose of its own skeleton*: the rotation ``G`` that takes the bone from its rest orientation
to its posed orientation, in the canonical model frame (``+y`` up, ``+z`` the direction the body
faces at rest, ``+x`` the body's own left, the frame of :mod:`smplify.body.base`). With the rest
direction ``d`` of the bone (unit vector from its head to its tail at rest), the posed direction
is ``G @ d``. Bones are named with anny's ``cmu_mb`` names (:data:`CMU_MB_BONES`) whatever the
source file calls them.

:mod:`smplify.priors.corpus` turns clips into rotations relative to the canonical T-pose
(:data:`T_POSE_DIRECTIONS`), which :mod:`smplify.priors.retarget` maps onto any rig.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["CMU_MB_BONES", "CMU_MB_PARENTS", "T_POSE_DIRECTIONS", "REST_RELATIVE_BONES", "MocapClip",
           "CMU_UNIT_M"]

#: anny's ``cmu_mb`` rig, in its bone order (the root first, parents before children).
CMU_MB_BONES: tuple[str, ...] = (
    "Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LowerBack", "Spine",
    "Spine1", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LThumb", "LeftFingerBase",
    "LeftHandFinger1", "Neck", "Neck1", "Head", "RightShoulder", "RightArm", "RightForeArm",
    "RightHand", "RThumb", "RightFingerBase", "RightHandFinger1", "RHipJoint", "RightUpLeg",
    "RightLeg", "RightFoot", "RightToeBase",
)

_PARENT_NAMES = {
    "LHipJoint": "Hips", "LeftUpLeg": "LHipJoint", "LeftLeg": "LeftUpLeg", "LeftFoot": "LeftLeg",
    "LeftToeBase": "LeftFoot", "LowerBack": "Hips", "Spine": "LowerBack", "Spine1": "Spine",
    "LeftShoulder": "Spine1", "LeftArm": "LeftShoulder", "LeftForeArm": "LeftArm",
    "LeftHand": "LeftForeArm", "LThumb": "LeftHand", "LeftFingerBase": "LeftHand",
    "LeftHandFinger1": "LeftFingerBase", "Neck": "Spine1", "Neck1": "Neck", "Head": "Neck1",
}
_PARENT_NAMES.update({
    k.replace("Left", "Right").replace("LThumb", "RThumb").replace("LHip", "RHip"):
    v.replace("Left", "Right").replace("LHip", "RHip")
    for k, v in list(_PARENT_NAMES.items()) if "Left" in k or k.startswith("L")
})

#: ``(31,)`` parent index of each bone of :data:`CMU_MB_BONES` (``-1`` for the root).
CMU_MB_PARENTS: np.ndarray = np.array(
    [-1] + [CMU_MB_BONES.index(_PARENT_NAMES[n]) for n in CMU_MB_BONES[1:]], dtype=np.int64)

#: One CMU length unit in metres: CMU ASF files declare ``length 0.45``, i.e. lengths are in
#: inches divided by 0.45; the CMU BVH conversions keep the same unit.
CMU_UNIT_M = 0.0254 / 0.45


def _t_pose() -> dict[str, np.ndarray]:
    up, down, fwd = (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)
    d = {
        "Hips": up, "LowerBack": up, "Spine": up, "Spine1": up, "Neck": up, "Neck1": up,
        "Head": up, "LHipJoint": (1.0, -1.0, 0.0), "LeftUpLeg": down, "LeftLeg": down,
        "LeftFoot": fwd, "LeftToeBase": fwd, "LeftShoulder": (1.0, 0.0, 0.0),
        "LeftArm": (1.0, 0.0, 0.0), "LeftForeArm": (1.0, 0.0, 0.0), "LeftHand": (1.0, 0.0, 0.0),
        "LeftFingerBase": (1.0, 0.0, 0.0), "LeftHandFinger1": (1.0, 0.0, 0.0),
        "LThumb": (1.0, 0.0, 1.0),
    }
    out = {}
    for name, v in d.items():
        v = np.asarray(v, dtype=np.float64)
        out[name] = v / np.linalg.norm(v)
        if name.startswith("Left") or name in ("LThumb", "LHipJoint"):
            mirrored = name.replace("Left", "Right").replace("LThumb", "RThumb").replace(
                "LHipJoint", "RHipJoint")
            out[mirrored] = out[name] * np.array([-1.0, 1.0, 1.0])
    return out


#: Canonical T-pose direction of each bone (unit, model frame): legs down, feet forward, spine
#: and head up, arms straight out sideways (``+x`` for the left arm), thumbs forward-out.
T_POSE_DIRECTIONS: dict[str, np.ndarray] = _t_pose()

#: Bones stored and retargeted relative to each skeleton's *own* rest orientation instead of by
#: direction: the clavicles. Their bone joins two points that skeletons place differently (CMU's
#: runs from its thorax joint up to the shoulder, 8-26 degrees above horizontal at rest, and its
#: rotation only ever raises it further; anny's runs from the sternum outwards, 10 degrees below
#: horizontal), so matching its direction raised anny's shoulders by about 30 degrees of clavicle
#: (7 cm) in every pose: the corpus' mean pose had a torso (mid-hip to mid-shoulder) of 49 cm
#: where anny's rest and Human3.6M's subjects have 40-43.
REST_RELATIVE_BONES: tuple[str, ...] = ("LeftShoulder", "RightShoulder")


@dataclasses.dataclass(frozen=True)
class MocapClip:
    """One motion file, read into the skeleton-agnostic form.

    Attributes:
        name: the motion's name, e.g. ``"02_01"`` or ``"backflip"`` (the file stem).
        bones: ``nb`` bone names, a subset of :data:`CMU_MB_BONES`; ``bones[0] == "Hips"``.
        rest_directions: ``(nb, 3)`` unit head-to-tail direction of each bone at rest, model frame.
        global_rotmat: ``(F, nb, 3, 3)`` float64, each bone's global rotation relative to its rest
            orientation (model frame); ``global_rotmat[:, 0]`` is the root orientation.
        root_position: ``(F, 3)`` root position, metres, model frame.
        fps: frames per second of the file.
        source: the file path it was read from.
    """

    name: str
    bones: tuple[str, ...]
    rest_directions: np.ndarray
    global_rotmat: np.ndarray
    root_position: np.ndarray
    fps: float
    source: str

    @property
    def num_frames(self) -> int:
        return int(self.global_rotmat.shape[0])
