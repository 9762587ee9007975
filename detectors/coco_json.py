"""Read COCO keypoint annotations (and COCO-WholeBody) as a detector.

The file is a COCO dataset JSON: ``images`` (``id``, ``file_name``) and ``annotations``
(``image_id``, ``keypoints`` = 17 ``x, y, v`` triplets, ``bbox`` = ``x, y, w, h``, optional
``score`` and ``track_id``). Images are matched by the base name of ``file_name``; when several
share it (PoseTrack's ``000000.jpg`` in every sequence) the one with the most trailing folders
in common with the image path wins (``.../seq1/000000.jpg`` matches ``images/val/seq1/000000.jpg``). When the person
category names its 17 keypoints differently from COCO (PoseTrack's ``head_bottom`` and
``head_top`` in place of the eyes), points are placed by name and the unnamed COCO joints
are missing. Visibility ``v = 0`` (not
labelled) gives confidence 0, ``v > 0`` (labelled, visible or occluded) confidence 1; a
``score``-style fractional value in (0, 1] is kept as it is.

COCO-WholeBody files (annotations with ``foot_kpts``, ``face_kpts``, ``lefthand_kpts``,
``righthand_kpts``) give the ``wholebody133`` layout; a part whose ``*_valid`` flag is false is
missing. Crowd annotations and annotations without any labelled keypoint are skipped. An image
that the file does not list, or lists without people, gives an empty list.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smplify.detectors.base import Detector, sort_people, note_unusable
from smplify.detectors.json_util import as_triplets, confidence_floor, image_key, load_json, malformed
from smplify.errors import ConfigError, KeypointFormatError
from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["CocoJsonReader", "WHOLEBODY_PARTS"]

# (annotation key, number of points, validity flag) in wholebody133 order after the body.
WHOLEBODY_PARTS = (("foot_kpts", 6, "foot_valid"), ("face_kpts", 68, "face_valid"),
                   ("lefthand_kpts", 21, "lefthand_valid"), ("righthand_kpts", 21, "righthand_valid"))


def _norm(name: str) -> str:
    s = str(name).replace("\\", "/")
    while s.startswith("./"):
        s = s[2:]
    return s.lstrip("/")


def _vis_to_conf(v: np.ndarray) -> np.ndarray:
    v = np.nan_to_num(v, nan=0.0)
    return np.where(v <= 0, 0.0, np.where(v < 1.0, v, 1.0)).astype(np.float32)


class CocoJsonReader(Detector):
    """People from a COCO / COCO-WholeBody keypoints JSON.

    Args:
        path: the JSON file.
        layout: ``"coco17"`` or ``"wholebody133"`` to force one (default: ``wholebody133`` when
            every annotation with keypoints has the whole-body parts, else ``coco17``).
        min_conf: confidences below this become 0.
    """

    name = "coco"

    def __init__(self, path: str | os.PathLike, *, layout: str | None = None, min_conf: float = 0.0):
        self.path = Path(path)
        self.min_conf = float(min_conf)
        data = load_json(self.path)
        with malformed(self.path, "COCO keypoints file"):
            self._index(data, layout)
        self._cache: dict[str, list[Keypoints2D]] = {}

    def _index(self, data, layout: str | None) -> None:
        """Index the parsed document's annotations by image name (see :meth:`match`)."""
        if not isinstance(data, dict) or not isinstance(data.get("annotations"), list) \
                or not isinstance(data.get("images"), list):
            raise KeypointFormatError(f"{self.path}: not a COCO keypoints file (expected an object with "
                                      f"'images' and 'annotations' lists)")
        anns = [a for a in data["annotations"] if isinstance(a, dict) and a.get("keypoints") is not None]
        wholebody = bool(anns) and all(all(k in a for k, _, _ in WHOLEBODY_PARTS) for a in anns)
        self.layout = get_layout(layout).name if layout else ("wholebody133" if wholebody else "coco17")
        if self.layout not in ("coco17", "wholebody133"):
            raise ConfigError(f"COCO reader for {self.path}: layout {layout!r} is not supported; "
                              f"use coco17 or wholebody133")
        if self.layout == "wholebody133" and not wholebody:
            raise KeypointFormatError(f"{self.path}: layout wholebody133 asked for, but the annotations lack "
                                      f"foot_kpts/face_kpts/lefthand_kpts/righthand_kpts")
        self._order = self._keypoint_order(data.get("categories"))
        self._by_name: dict[str, list] = {}   # normalised file_name -> annotations
        self._by_base: dict[str, list[str]] = {}  # base name -> file_names
        self._by_id: dict = {}
        for img in data["images"]:
            if isinstance(img, dict) and isinstance(img.get("file_name"), str):
                name = _norm(img["file_name"])
                self._by_id[img.get("id")] = name
                self._by_name.setdefault(name, [])
                if name not in self._by_base.setdefault(image_key(name), []):
                    self._by_base[image_key(name)].append(name)
        for a in anns:
            if a.get("iscrowd"):
                continue
            name = self._by_id.get(a.get("image_id"))
            if name is None:
                continue
            self._by_name[name].append(a)

    @staticmethod
    def _keypoint_order(categories) -> np.ndarray | None:
        """Index of each COCO-17 joint in the file's keypoint list (-1: absent), or ``None`` = same."""
        cats = [c for c in categories or [] if isinstance(c, dict) and isinstance(c.get("keypoints"), list)]
        person = next((c for c in cats if c.get("name") == "person"), cats[0] if cats else None)
        if person is None or len(person["keypoints"]) != 17:
            return None
        names = [str(n) for n in person["keypoints"]]
        coco = get_layout("coco17").joints
        if tuple(names) == coco:
            return None
        return np.array([names.index(j) if j in names else -1 for j in coco], np.int64)

    def match(self, image_path: str) -> str | None:
        """The ``file_name`` (normalised) that ``image_path`` refers to, or ``None``.

        Among the file names with the image's base name, the one sharing the most trailing
        folders with ``image_path`` wins; a tie between several raises :class:`ConfigError`.
        """
        parts = _norm(image_path).split("/")
        same = self._by_base.get(parts[-1], [])
        if len(same) <= 1:
            return same[0] if same else None

        def common(name: str) -> int:
            n = 0
            for a, b in zip(reversed(name.split("/")), reversed(parts)):
                if a != b:
                    break
                n += 1
            return n

        scores = sorted(((common(n), n) for n in same), reverse=True)
        if scores[0][0] > scores[1][0]:
            return scores[0][1]
        raise ConfigError(f"{self.path} lists {len(same)} images named {parts[-1]!r} ({', '.join(same[:3])}); "
                          f"pass the image path with its folders, e.g. {same[0]!r}")

    def image_names(self) -> list[str]:
        """The image file names the JSON lists."""
        return sorted(self._by_name)

    def _person(self, a: dict) -> Keypoints2D | None:
        aid = a.get("id", "?")
        xy, v = as_triplets(a["keypoints"], 17, path=self.path, what=f"annotation {aid} keypoints")
        c = _vis_to_conf(v)
        if self._order is not None:
            have = self._order >= 0
            xy = np.where(have[:, None], xy[np.maximum(self._order, 0)], 0.0).astype(np.float32)
            c = np.where(have, c[np.maximum(self._order, 0)], 0.0).astype(np.float32)
        xys, confs = [xy], [c]
        if self.layout == "wholebody133":
            for key, k, flag in WHOLEBODY_PARTS:
                pxy, pv = as_triplets(a[key], k, path=self.path, what=f"annotation {aid} {key}")
                c = _vis_to_conf(pv)
                if a.get(flag) is False:
                    c = np.zeros_like(c)
                xys.append(pxy)
                confs.append(c)
        conf = confidence_floor(np.concatenate(confs), self.min_conf)
        if not (conf > 0).any():
            return None
        bbox = None
        b = a.get("bbox")
        if isinstance(b, (list, tuple)) and len(b) == 4 and all(isinstance(t, (int, float)) for t in b) \
                and b[2] > 0 and b[3] > 0:
            bbox = np.array([b[0], b[1], b[0] + b[2], b[1] + b[3]], np.float32)
        score = a.get("score")
        return Keypoints2D(self.layout, np.concatenate(xys), conf, bbox=bbox,
                           track_id=a.get("track_id") if isinstance(a.get("track_id"), int) else None,
                           score=float(score) if isinstance(score, (int, float)) else None)

    def people_for(self, file_name: str) -> list[Keypoints2D]:
        """People annotated in the image ``file_name`` (a path or base name, see :meth:`match`)."""
        key = self.match(file_name)
        if key is None:
            return []
        if key not in self._cache:
            entries = self._by_name.get(key, [])
            with malformed(self.path, "COCO keypoints file"):
                people = [p for p in (self._person(a) for a in entries) if p is not None]
            self._cache[key] = (sort_people(people), len(entries) - len(people))
        people, dropped = self._cache[key]
        note_unusable(dropped)
        return list(people)

    def detect(self, image: np.ndarray | None = None, *, image_path: str | None = None) -> list[Keypoints2D]:
        if image_path is None:
            if len(self._by_name) != 1:
                raise ConfigError(f"the COCO reader for {str(self.path)!r} lists {len(self._by_name)} images "
                                  f"and matches them by file name; pass image_path= to detect()")
            image_path = next(iter(self._by_name))
        return self.people_for(image_path)
