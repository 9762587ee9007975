"""Read MPII-style annotation JSON (mmpose's conversion) as a detector.

The file is a list of ``{"image": "name.jpg", "joints": [[x, y] x 16], "joints_vis": [16 x 0/1],
"center": [x, y], "scale": s}``, one entry per person, in the ``mpii16`` layout. A joint with
``joints_vis = 0`` (or negative coordinates, MPII's marker for "not labelled") has confidence 0.
Images are matched by base name; an image without entries gives an empty list.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smplify.detectors.base import Detector, sort_people, note_unusable
from smplify.detectors.json_util import image_key, load_json, malformed
from smplify.errors import ConfigError, KeypointFormatError
from smplify.keypoints import Keypoints2D

__all__ = ["MpiiJsonReader"]


class MpiiJsonReader(Detector):
    """People from an MPII-style JSON list (``mpii16`` layout).

    Args:
        path: the JSON file.
    """

    name = "mpii"
    layout = "mpii16"

    def __init__(self, path: str | os.PathLike, *, layout: str | None = None):
        self.path = Path(path)
        if layout is not None and layout.lower() not in ("mpii", "mpii16"):
            raise ConfigError(f"MPII reader for {self.path}: layout is always mpii16, not {layout!r}")
        data = load_json(self.path)
        if not isinstance(data, list):
            raise KeypointFormatError(f"{self.path}: not an MPII-style file (expected a list of "
                                      f"{{image, joints, joints_vis}} objects)")
        with malformed(self.path, "MPII-style keypoint file"):
            self._by_name: dict[str, list[Keypoints2D]] = {}
            self._unusable: dict[str, int] = {}  # image key -> entries with no labelled joint
            for i, e in enumerate(data):
                if not isinstance(e, dict) or "image" not in e or "joints" not in e:
                    raise KeypointFormatError(f"{self.path}: entry {i} lacks 'image' or 'joints'")
                try:
                    xy = np.asarray(e["joints"], dtype=np.float32)
                    vis = np.asarray(e.get("joints_vis", np.ones(len(xy))), dtype=np.float32).reshape(-1)
                except (TypeError, ValueError):
                    raise KeypointFormatError(f"{self.path}: entry {i} has non-numeric joints") from None
                if xy.shape != (16, 2) or vis.shape != (16,):
                    raise KeypointFormatError(f"{self.path}: entry {i} has joints of shape {xy.shape} and joints_vis "
                                              f"of {vis.shape}, expected (16, 2) and (16,)")
                conf = ((vis > 0) & (xy >= 0).all(axis=1)).astype(np.float32)
                if conf.any():
                    self._by_name.setdefault(image_key(e["image"]), []).append(Keypoints2D("mpii16", xy, conf))
                else:
                    self._unusable[image_key(e["image"])] = self._unusable.get(image_key(e["image"]), 0) + 1

    def detect(self, image: np.ndarray | None = None, *, image_path: str | None = None) -> list[Keypoints2D]:
        if image_path is None:
            if len(self._by_name) != 1:
                raise ConfigError(f"the MPII reader for {str(self.path)!r} matches entries to images by "
                                  f"file name; pass image_path= to detect()")
            image_path = next(iter(self._by_name))
        note_unusable(self._unusable.get(image_key(image_path), 0))
        return sort_people(self._by_name.get(image_key(image_path), []))
