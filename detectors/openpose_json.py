"""Read OpenPose JSON keypoint files (``--write_json`` output) as a detector.

Each file is ``{"people": [{"pose_keypoints_2d": [...], "hand_left_keypoints_2d": [...],
"hand_right_keypoints_2d": [...], "face_keypoints_2d": [...]}, ...]}`` with flat
``x, y, confidence`` triplets in pixels. The body part is BODY_25 (75 values) or COCO-18 (54),
told apart by length; hands are 21 points each, the face 70. Empty or absent parts are missing.

Returned layout per file: ``body25_hands_face`` when any person has a face, else
``body25_hands`` when any has hands, else ``body25`` (or ``openpose_coco18`` for a COCO-18 body
without hands or face). A COCO-18 body with hands or face is placed into the BODY_25-based layout
by joint name (``mid_hip`` is the midpoint of the hips, the feet are missing).

Files written by ``smplify detect`` also carry the detector's own keypoints
(``native_layout`` + ``native_keypoints_2d``, see :mod:`smplify.io.openpose_writer`);
with ``native=True`` (the default) those are returned instead, so nothing is lost by the
conversion to BODY_25. Plain OpenPose files have no such fields and read as described above.

Matching to images: the reader is built on one file (used for every image) or on a folder,
where the image ``photo.jpg`` reads ``photo_keypoints.json`` (or ``photo.json``). An image
with no file in the folder, or a file with ``"people": []``, gives an empty list.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smplify.detectors.base import Detector, sort_people, note_unusable
from smplify.detectors.json_util import as_triplets, confidence_floor, load_json, malformed, require_image_path
from smplify.errors import InputFileError, KeypointFormatError, LayoutError
from smplify.keypoints import Keypoints2D, convert_layout, get_layout

__all__ = ["OpenPoseJsonReader", "read_openpose_json", "parse_openpose"]

_POSE_LAYOUTS = {25: "body25", 18: "openpose_coco18"}


def _part(person: dict, key: str, k: int, path) -> tuple[np.ndarray, np.ndarray] | None:
    vals = person.get(key)
    if vals is None or (isinstance(vals, list) and len(vals) == 0):
        return None
    return as_triplets(vals, k, path=path, what=key)


def _person_id(person: dict) -> int | None:
    pid = person.get("person_id")
    if isinstance(pid, list):
        pid = pid[0] if pid else None
    if isinstance(pid, (int, float)) and not isinstance(pid, bool) and pid >= 0:
        return int(pid)
    return None


def _native(data: dict, path, min_conf: float) -> list[Keypoints2D] | None:
    """The ``native_*`` people of a file written by ``smplify detect``, or ``None``."""
    people = data["people"]
    if not people or not all(isinstance(p, dict) and isinstance(p.get("native_layout"), str)
                             and isinstance(p.get("native_keypoints_2d"), list) for p in people):
        return None
    out = []
    for i, p in enumerate(people):
        try:
            lay = get_layout(p["native_layout"])
        except LayoutError:
            return None  # a layout this installation lacks: fall back to the OpenPose fields
        xy, conf = as_triplets(p["native_keypoints_2d"], len(lay), path=path,
                               what=f"people[{i}].native_keypoints_2d")
        conf = confidence_floor(conf, min_conf)
        if not (conf > 0).any():
            note_unusable()
            continue
        box = p.get("bbox")
        box = np.asarray(box, np.float32) if isinstance(box, list) and len(box) == 4 else None
        score = p.get("score")
        out.append(Keypoints2D(lay.name, xy, conf, bbox=box, track_id=_person_id(p),
                               score=float(score) if isinstance(score, (int, float)) else None))
    return sort_people(out)


def parse_openpose(data, path: str | os.PathLike = "<json>", *, min_conf: float = 0.0,
                   native: bool = True) -> list[Keypoints2D]:
    """People of one parsed OpenPose JSON document, largest first (see the module docstring).

    Raises:
        KeypointFormatError: not an OpenPose document, or a part with the wrong number of values.
    """
    if not isinstance(data, dict) or not isinstance(data.get("people"), list):
        raise KeypointFormatError(f"{path}: not an OpenPose JSON file (expected an object with a "
                                  f"'people' list)")
    if native:
        found = _native(data, path, min_conf)
        if found is not None:
            return found
    parsed = []
    for i, person in enumerate(data["people"]):
        if not isinstance(person, dict):
            raise KeypointFormatError(f"{path}: people[{i}] must be an object, found {type(person).__name__}")
        pose = person.get("pose_keypoints_2d") or []
        if not isinstance(pose, list):
            raise KeypointFormatError(f"{path}: people[{i}].pose_keypoints_2d must be a list of numbers, "
                                      f"found {type(pose).__name__}")
        if len(pose) % 3 != 0 or len(pose) // 3 not in (*_POSE_LAYOUTS, 0):
            raise KeypointFormatError(
                f"{path}: people[{i}].pose_keypoints_2d has {len(pose)} values, expected 75 "
                f"(BODY_25: 25 keypoints x 3) or 54 (COCO-18: 18 x 3); regenerate the file with OpenPose "
                f"(or smplify detect), or give CSV rows x,y,conf with --layout")
        body = as_triplets(pose, len(pose) // 3, path=path, what=f"people[{i}].pose_keypoints_2d") if pose else None
        parts = {key: _part(person, key, k, path) for key, k in
                 (("hand_left_keypoints_2d", 21), ("hand_right_keypoints_2d", 21), ("face_keypoints_2d", 70))}
        parsed.append((body, parts, _person_id(person), i))
    has_face = any(p["face_keypoints_2d"] is not None for _, p, _, _ in parsed)
    has_hands = any(p["hand_left_keypoints_2d"] is not None or p["hand_right_keypoints_2d"] is not None
                    for _, p, _, _ in parsed)
    all_coco18 = all(b is not None and len(b[1]) == 18 for b, _, _, _ in parsed)
    if has_face:
        layout = "body25_hands_face"
    elif has_hands:
        layout = "body25_hands"
    elif parsed and all_coco18:
        layout = "openpose_coco18"
    else:
        layout = "body25"
    n_lay = len(get_layout(layout))
    people = []
    for body, parts, pid, i in parsed:
        xy = np.zeros((n_lay, 2), np.float32)
        conf = np.zeros(n_lay, np.float32)
        if body is not None:
            bxy, bc = body
            src = _POSE_LAYOUTS[len(bc)]
            if src != "body25" and layout != src:
                bxy, bc = convert_layout(bxy, np.nan_to_num(bc), src, "body25")
            xy[: len(bc)], conf[: len(bc)] = bxy, bc
        offset = 25
        for key, k in (("hand_left_keypoints_2d", 21), ("hand_right_keypoints_2d", 21), ("face_keypoints_2d", 70)):
            if offset + k > n_lay:
                break
            if parts[key] is not None:
                xy[offset: offset + k], conf[offset: offset + k] = parts[key]
            offset += k
        conf = confidence_floor(conf, min_conf)
        conf = np.where(np.isfinite(xy).all(axis=1), conf, 0.0)
        if not (conf > 0).any():
            note_unusable()
            continue  # an entry with no usable point is no person
        people.append(Keypoints2D(layout, xy, conf, track_id=pid))
    return sort_people(people)


def read_openpose_json(path: str | os.PathLike, *, min_conf: float = 0.0, native: bool = True) -> list[Keypoints2D]:
    """Read one OpenPose JSON file (see :func:`parse_openpose`)."""
    data = load_json(path)
    with malformed(path, "OpenPose JSON file"):
        return parse_openpose(data, path, min_conf=min_conf, native=native)


class OpenPoseJsonReader(Detector):
    """OpenPose JSON keypoints, from one file or a folder of ``<stem>_keypoints.json`` files.

    Args:
        path: a JSON file (returned for every image) or a folder.
        min_conf: confidences below this become 0.
        native: return the ``native_*`` keypoints of files written by ``smplify detect``.
    """

    name = "openpose"
    layout = "body25"

    def __init__(self, path: str | os.PathLike, *, min_conf: float = 0.0, native: bool = True):
        self.path = Path(path)
        if not self.path.exists():
            raise InputFileError(f"OpenPose keypoints {str(self.path)!r} do not exist; check the path")
        self.min_conf = float(min_conf)
        self.native = bool(native)

    def file_for(self, image_path: str | None) -> Path | None:
        """The JSON file holding ``image_path``'s keypoints, or ``None`` when the folder has none."""
        if self.path.is_file():
            return self.path
        stem = Path(require_image_path(image_path, "OpenPose", self.path)).stem
        for name in (f"{stem}_keypoints.json", f"{stem}.json"):
            if (self.path / name).is_file():
                return self.path / name
        return None

    def detect(self, image: np.ndarray | None = None, *, image_path: str | None = None) -> list[Keypoints2D]:
        f = self.file_for(image_path)
        if f is None:
            return []
        people = read_openpose_json(f, min_conf=self.min_conf, native=self.native)
        if people:
            self.layout = people[0].layout
        return people
