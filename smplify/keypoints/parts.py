"""Which part of the body each keypoint of a layout belongs to, from its name.

Classes: 0 body, 1 hand (finger points), 2 face (``face*`` points and mediapipe's face mesh,
``mp_face*``). Two views, because the body fit and the hands-and-face stages were tuned apart:
:func:`keypoint_classes` counts BlazePose's ``*_foot_index`` among the hand points (the body
stages' weights were tuned so); :func:`part_classes` counts the feet and the knuckles as body
points (a BlazePose foot point is no finger), as the hands and face stages and the people
ranking want them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["keypoint_classes", "part_classes"]

_HAND_WORDS = ("thumb", "index", "middle", "ring", "pinky", "hand_root")


def keypoint_classes(names) -> np.ndarray:
    """``(K,)`` int classes of the keypoint ``names`` (see the module doc)."""
    out = np.zeros(len(names), np.int64)
    for i, n in enumerate(names):
        if n.startswith(("face", "mp_face")):
            out[i] = 2
        elif any(w in n for w in _HAND_WORDS) and "knuckle" not in n:
            out[i] = 1
    return out


def part_classes(names) -> np.ndarray:
    """``(K,)`` int: :func:`keypoint_classes` with the ``*_foot_index`` and ``*knuckle`` points
    counted as body points."""
    cls = keypoint_classes(names)
    body = np.array([n.endswith(("knuckle", "foot_index")) for n in names], bool)
    return np.where(body, 0, cls)
