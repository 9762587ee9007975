"""Write people as OpenPose-style JSON (``--write_json`` format), atomically.

Each person's keypoints are converted by joint name to ``body25_hands_face`` and split into
``pose_keypoints_2d`` (25 x 3), ``hand_left_keypoints_2d`` / ``hand_right_keypoints_2d``
(21 x 3 each) and ``face_keypoints_2d`` (70 x 3), flat ``x, y, confidence`` in pixels. A part
the source layout has no joint of is written as an empty list, as OpenPose does for parts it did
not run. Extra fields that OpenPose readers ignore keep the source exactly:
``native_layout`` (layout name), ``native_joints`` (its joint names, once per file at the top
level), ``native_keypoints_2d`` (flat triplets in that layout), ``bbox`` (x0, y0, x1, y1),
``score`` and the ``person_id`` (track id, or -1).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from smplify.io.atomic import atomic_write_bytes as _atomic_write_bytes
from smplify.keypoints import Keypoints2D, get_layout, layout_mapping

__all__ = ["openpose_dict", "write_openpose_json", "atomic_write_bytes"]

_PARTS = (("pose_keypoints_2d", 0, 25), ("hand_left_keypoints_2d", 25, 46),
          ("hand_right_keypoints_2d", 46, 67), ("face_keypoints_2d", 67, 137))


def _flat(xy: np.ndarray, conf: np.ndarray) -> list[float]:
    arr = np.concatenate([np.asarray(xy, np.float64), np.asarray(conf, np.float64)[:, None]], axis=1)
    arr[conf <= 0, :2] = 0.0
    return [round(float(v), 3) for v in arr.reshape(-1)]


def openpose_dict(people: Sequence[Keypoints2D], *, extra: dict | None = None) -> dict:
    """The OpenPose JSON document for ``people`` (see the module docstring)."""
    out_people = []
    layouts = []
    for p in people:
        _, _, valid = layout_mapping(p.layout, "body25_hands_face")
        full = p.to_layout("body25_hands_face")
        entry: dict = {"person_id": [-1 if p.track_id is None else int(p.track_id)]}
        for key, a, b in _PARTS:
            entry[key] = _flat(full.xy[a:b], full.conf[a:b]) if valid[a:b].any() else []
        for key in ("pose_keypoints_3d", "face_keypoints_3d", "hand_left_keypoints_3d", "hand_right_keypoints_3d"):
            entry[key] = []
        entry["native_layout"] = p.layout
        entry["native_keypoints_2d"] = _flat(p.xy, p.conf)
        entry["bbox"] = None if p.bbox is None else [round(float(v), 2) for v in p.bbox]
        entry["score"] = None if p.score is None else round(float(p.score), 4)
        out_people.append(entry)
        if p.layout not in layouts:
            layouts.append(p.layout)
    doc: dict = {"version": 1.3, "people": out_people}
    doc["native_joints"] = {name: list(get_layout(name).joints) for name in layouts}
    if extra:
        doc.update(extra)
    return doc


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically, creating its folder first; returns the path.

    :func:`smplify.io.atomic.atomic_write_bytes` with ``parents=True`` (kept here for
    ``smplify detect``, which writes into a ``--out`` folder that may not exist yet).
    """
    return _atomic_write_bytes(path, data, parents=True)


def write_openpose_json(path: str | os.PathLike, people: Sequence[Keypoints2D], *,
                        extra: dict | None = None) -> Path:
    """Write ``people`` to ``path`` as OpenPose JSON, atomically; returns the path.

    ``extra`` adds top-level fields (e.g. ``{"image": "photo.jpg", "detector": "blazepose"}``).
    """
    text = json.dumps(openpose_dict(people, extra=extra), separators=(",", ":"))
    return atomic_write_bytes(path, text.encode("utf-8"))
