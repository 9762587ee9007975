"""Named 2D/3D keypoint layouts and their skeletons.

A layout is an ordered tuple of joint *names* from one shared vocabulary, so that the same point
has the same name in every layout (``left_wrist`` is COCO's, OpenPose's, BlazePose's and
H36M's left wrist). The fitter and the converters match joints by name, never by bare index.
"Left" is always the person's own left.

Layouts: ``coco17``, ``coco17_feet`` (COCO-17 + 6 foot points, the COCO-WholeBody order),
``openpose_coco18``, ``body25``, ``body25_hands`` (+2x21), ``body25_hands_face`` (+70),
``blazepose33``, ``blazepose33_hands`` (+2x21), ``wholebody133``, ``h36m17``, ``mpii16``, ``hand21_left``/``hand21_right``,
``mediapipe_face468`` (mediapipe's face mesh, ``mp_face0`` .. ``mp_face467``; its contours in
:mod:`smplify.keypoints.face468`), ``blazepose33_face468`` and ``blazepose33_hands_face468``
(BlazePose + hands + that face, what ``BlazePoseDetector(face=True)`` gives).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

from smplify.errors import LayoutError
from smplify.keypoints.face468 import FACE468, FACE468_EDGES

__all__ = ["Layout", "get_layout", "layout_names", "register_layout", "LAYOUT_ALIASES"]


@dataclasses.dataclass(frozen=True)
class Layout:
    """An ordered set of named keypoints.

    Attributes:
        name: registry name, e.g. ``"coco17"``.
        joints: the joint names, in the layout's index order (length K).
        edges: skeleton edges as pairs of joint names, for drawing.
    """

    name: str
    joints: tuple[str, ...]
    edges: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if len(set(self.joints)) != len(self.joints):
            dup = sorted({j for j in self.joints if self.joints.count(j) > 1})
            raise LayoutError(f"layout {self.name!r} repeats joint names {dup}")
        for a, b in self.edges:
            if a not in self.joints or b not in self.joints:
                raise LayoutError(f"layout {self.name!r} has an edge ({a}, {b}) on unknown joints")

    def __len__(self) -> int:
        return len(self.joints)

    def index(self, joint: str) -> int:
        """Index of ``joint`` in this layout; raises :class:`LayoutError` if absent."""
        try:
            return self._index_map()[joint]
        except KeyError:
            raise LayoutError(f"layout {self.name!r} has no joint {joint!r}") from None

    def _index_map(self) -> dict[str, int]:
        return _index_map(self.joints)

    def edge_indices(self) -> list[tuple[int, int]]:
        """Skeleton edges as index pairs into this layout."""
        m = self._index_map()
        return [(m[a], m[b]) for a, b in self.edges]

    def flip_permutation(self) -> list[int]:
        """Index permutation that swaps every left joint with its right twin: ``left_*`` with
        ``right_*`` and ``*_left`` with ``*_right`` (BlazePose's ``mouth_left``); a joint without
        a twin in the layout maps to itself."""
        m = self._index_map()
        out = []
        for j in self.joints:
            twin = j
            for a, b in (("left_", "right_"), ("right_", "left_"), ("_left", "_right"), ("_right", "_left")):
                if a in j:
                    twin = j.replace(a, b)
                    break
            out.append(m.get(twin, m[j]))
        return out


@lru_cache(maxsize=None)
def _index_map(joints: tuple[str, ...]) -> dict[str, int]:
    return {j: i for i, j in enumerate(joints)}


def _sided(names: list[str]) -> list[str]:
    return [f"{s}_{n}" for n in names for s in ("left", "right")]


COCO17 = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
)
FEET6 = (
    "left_big_toe", "left_small_toe", "left_heel", "right_big_toe", "right_small_toe", "right_heel",
)
_COCO_EDGES = (
    ("nose", "left_eye"), ("nose", "right_eye"), ("left_eye", "left_ear"), ("right_eye", "right_ear"),
    ("left_shoulder", "right_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"), ("left_hip", "right_hip"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
)
_FEET_EDGES = (
    ("left_ankle", "left_heel"), ("left_ankle", "left_big_toe"), ("left_big_toe", "left_small_toe"),
    ("right_ankle", "right_heel"), ("right_ankle", "right_big_toe"), ("right_big_toe", "right_small_toe"),
)

# OpenPose BODY_25 (neck and mid_hip are midpoints of the shoulders and hips).
BODY25 = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder", "left_elbow",
    "left_wrist", "mid_hip", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
    "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear",
    "left_big_toe", "left_small_toe", "left_heel", "right_big_toe", "right_small_toe", "right_heel",
)
_BODY25_EDGES = (
    ("nose", "neck"), ("neck", "right_shoulder"), ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"), ("neck", "left_shoulder"), ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"), ("neck", "mid_hip"), ("mid_hip", "right_hip"), ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"), ("mid_hip", "left_hip"), ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"), ("nose", "right_eye"), ("right_eye", "right_ear"), ("nose", "left_eye"),
    ("left_eye", "left_ear"),
) + _FEET_EDGES

OPENPOSE_COCO18 = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder", "left_elbow",
    "left_wrist", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
    "right_eye", "left_eye", "right_ear", "left_ear",
)


def hand21(side: str) -> tuple[str, ...]:
    """The 21 OpenPose / COCO-WholeBody hand points of one side (``"left"`` or ``"right"``).

    Order: wrist (``{side}_hand_root``), then thumb, index, middle, ring, pinky, each from the
    base joint (1) to the tip (4).
    """
    names = [f"{side}_hand_root"]
    for finger in ("thumb", "index", "middle", "ring", "pinky"):
        names += [f"{side}_{finger}{i}" for i in range(1, 5)]
    return tuple(names)


def _hand_edges(side: str) -> tuple[tuple[str, str], ...]:
    edges = []
    for finger in ("thumb", "index", "middle", "ring", "pinky"):
        chain = [f"{side}_hand_root"] + [f"{side}_{finger}{i}" for i in range(1, 5)]
        edges += list(zip(chain[:-1], chain[1:]))
    return tuple(edges)


FACE68 = tuple(f"face{i}" for i in range(68))
FACE70 = FACE68 + ("face_right_pupil", "face_left_pupil")
# mediapipe's face mesh (face_landmark): 468 points in its own index order; not 300-W's points,
# so not named like FACE68's.
MEDIAPIPE_FACE468 = FACE468  # mp_face0 .. mp_face467 (smplify.keypoints.face468)

BLAZEPOSE33 = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_pinky_knuckle", "right_pinky_knuckle", "left_index_knuckle", "right_index_knuckle",
    "left_thumb_knuckle", "right_thumb_knuckle", "left_hip", "right_hip", "left_knee", "right_knee",
    "left_ankle", "right_ankle", "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)
_BLAZEPOSE_EDGES = _COCO_EDGES[4:] + (
    ("nose", "left_eye"), ("nose", "right_eye"), ("left_eye", "left_ear"), ("right_eye", "right_ear"),
    ("mouth_left", "mouth_right"),
    ("left_wrist", "left_pinky_knuckle"), ("left_wrist", "left_index_knuckle"), ("left_wrist", "left_thumb_knuckle"),
    ("right_wrist", "right_pinky_knuckle"), ("right_wrist", "right_index_knuckle"), ("right_wrist", "right_thumb_knuckle"),
    ("left_ankle", "left_heel"), ("left_heel", "left_foot_index"), ("left_ankle", "left_foot_index"),
    ("right_ankle", "right_heel"), ("right_heel", "right_foot_index"), ("right_ankle", "right_foot_index"),
)

# Human3.6M's 17 evaluation joints (mocap joint centres; hips are the hip joint centres).
H36M17 = (
    "pelvis", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
    "spine", "thorax", "neck_nose", "head_top", "left_shoulder", "left_elbow", "left_wrist",
    "right_shoulder", "right_elbow", "right_wrist",
)
_H36M_EDGES = (
    ("pelvis", "right_hip"), ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("pelvis", "left_hip"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("pelvis", "spine"), ("spine", "thorax"), ("thorax", "neck_nose"), ("neck_nose", "head_top"),
    ("thorax", "left_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("thorax", "right_shoulder"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
)

MPII16 = (
    "right_ankle", "right_knee", "right_hip", "left_hip", "left_knee", "left_ankle", "pelvis",
    "thorax", "upper_neck", "head_top", "right_wrist", "right_elbow", "right_shoulder",
    "left_shoulder", "left_elbow", "left_wrist",
)
_MPII_EDGES = (
    ("right_ankle", "right_knee"), ("right_knee", "right_hip"), ("right_hip", "pelvis"),
    ("pelvis", "left_hip"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("pelvis", "thorax"), ("thorax", "upper_neck"), ("upper_neck", "head_top"),
    ("thorax", "right_shoulder"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("thorax", "left_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
)

_HANDS = hand21("left") + hand21("right")
_HAND_EDGES = _hand_edges("left") + _hand_edges("right")

_REGISTRY: dict[str, Layout] = {}

# Short names users type on the command line.
LAYOUT_ALIASES = {
    "coco": "coco17", "coco_17": "coco17", "body_25": "body25", "openpose": "body25",
    "coco18": "openpose_coco18", "blazepose": "blazepose33", "wholebody": "wholebody133",
    "coco_wholebody": "wholebody133", "h36m": "h36m17", "mpii": "mpii16",
}


def register_layout(layout: Layout) -> Layout:
    """Add a layout to the registry (third-party detectors may add their own)."""
    _REGISTRY[layout.name] = layout
    return layout


for _layout in (
    Layout("coco17", COCO17, _COCO_EDGES),
    Layout("coco17_feet", COCO17 + FEET6, _COCO_EDGES + _FEET_EDGES),
    Layout("openpose_coco18", OPENPOSE_COCO18, tuple(e for e in _BODY25_EDGES
                                                     if e[0] in OPENPOSE_COCO18 and e[1] in OPENPOSE_COCO18
                                                     and "mid_hip" not in e)
           + (("neck", "right_hip"), ("neck", "left_hip"))),
    Layout("body25", BODY25, _BODY25_EDGES),
    Layout("body25_hands", BODY25 + _HANDS, _BODY25_EDGES + _HAND_EDGES),
    Layout("body25_hands_face", BODY25 + _HANDS + FACE70, _BODY25_EDGES + _HAND_EDGES),
    Layout("blazepose33", BLAZEPOSE33, _BLAZEPOSE_EDGES),
    Layout("blazepose33_hands", BLAZEPOSE33 + _HANDS, _BLAZEPOSE_EDGES + _HAND_EDGES),
    Layout("wholebody133", COCO17 + FEET6 + FACE68 + _HANDS, _COCO_EDGES + _FEET_EDGES + _HAND_EDGES),
    Layout("h36m17", H36M17, _H36M_EDGES),
    Layout("mpii16", MPII16, _MPII_EDGES),
    Layout("hand21_left", hand21("left"), _hand_edges("left")),
    Layout("hand21_right", hand21("right"), _hand_edges("right")),
    Layout("mediapipe_face468", MEDIAPIPE_FACE468, FACE468_EDGES),
    Layout("blazepose33_face468", BLAZEPOSE33 + FACE468, _BLAZEPOSE_EDGES + FACE468_EDGES),
    Layout("blazepose33_hands_face468", BLAZEPOSE33 + _HANDS + FACE468,
           _BLAZEPOSE_EDGES + _HAND_EDGES + FACE468_EDGES),
):
    register_layout(_layout)


def layout_names() -> list[str]:
    """Names of every registered layout."""
    return sorted(_REGISTRY)


def get_layout(name: str | Layout) -> Layout:
    """Look a layout up by name or alias (case-insensitive); raises :class:`LayoutError`."""
    if isinstance(name, Layout):
        return name
    key = LAYOUT_ALIASES.get(name.lower(), name.lower())
    try:
        return _REGISTRY[key]
    except KeyError:
        raise LayoutError(
            f"unknown keypoint layout {name!r}; choose one of: {', '.join(layout_names())}"
        ) from None
