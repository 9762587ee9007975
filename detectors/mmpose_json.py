"""Read MMPose prediction JSON as a detector.

Accepted shapes of a file:

- a list of instances, as ``MMPoseInferencer(..., pred_out_dir=DIR)`` writes per image
  (``DIR/<stem>.json``): ``[{"keypoints": [[x, y], ...], "keypoint_scores": [...],
  "bbox": [[x0, y0, x1, y1]], "bbox_score": s}, ...]``;
- ``{"meta_info": {...}, "instance_info": [instance, ...]}`` (mmpose's image demo);
- ``{"meta_info": {...}, "instance_info": [{"frame_id": n, "instances": [...]}, ...]}``
  (mmpose's video demo); ``detect()`` then picks the frame whose ``frame_id`` equals the
  trailing number of the image's stem (``frame_000012.jpg`` -> 12), or use
  :meth:`MMPoseJsonReader.detect_frame`;
- ``{"instances": [...]}``.

``keypoints`` may also be ``(K, 3)`` rows of ``x, y, score`` when ``keypoint_scores`` is absent.
The layout comes from the ``layout`` argument, else ``meta_info.dataset_name``, else the number
of keypoints (17 -> coco17, 133 -> wholebody133, 16 -> mpii16, 25 -> body25, 33 -> blazepose33).
A folder is matched by stem (``<stem>.json`` or ``<stem>_keypoints.json``); an image with no
file, or no instances, gives an empty list.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from smplify.detectors.base import Detector, sort_people, note_unusable
from smplify.detectors.json_util import confidence_floor, load_json, malformed, require_image_path
from smplify.errors import ConfigError, InputFileError, KeypointFormatError, LayoutError
from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["MMPoseJsonReader", "parse_mmpose_instances", "DATASET_LAYOUTS", "layout_for_count"]

DATASET_LAYOUTS = {"coco": "coco17", "coco_wholebody": "wholebody133", "mpii": "mpii16",
                   "h36m": "h36m17", "body25": "body25", "openpose": "body25"}
_COUNT_LAYOUTS = {17: "coco17", 133: "wholebody133", 16: "mpii16", 25: "body25", 33: "blazepose33"}


def layout_for_count(k: int, source: str) -> str:
    """Default layout for ``k`` keypoints; raises :class:`LayoutError` when there is none."""
    if k in _COUNT_LAYOUTS:
        return _COUNT_LAYOUTS[k]
    raise LayoutError(f"{source}: {k} keypoints per person match no default layout; name it with "
                      f"--detector-layout (layouts with {k} points: "
                      f"{', '.join(n for n in _layout_names_with(k)) or 'none registered'})")


def _layout_names_with(k: int) -> list[str]:
    from smplify.keypoints import layout_names

    return [n for n in layout_names() if len(get_layout(n)) == k]


def _bbox(inst: dict) -> np.ndarray | None:
    b = inst.get("bbox")
    try:
        arr = np.asarray(b, dtype=np.float32).reshape(-1)
    except (TypeError, ValueError):
        return None
    return arr[:4] if arr.size >= 4 and np.isfinite(arr[:4]).all() and arr[2] > arr[0] and arr[3] > arr[1] else None


def parse_mmpose_instances(instances, layout: str | None, source: str, *, min_conf: float = 0.0) -> list[Keypoints2D]:
    """Instances (list of dicts) as :class:`Keypoints2D`, largest first."""
    if not isinstance(instances, list):
        raise KeypointFormatError(f"{source}: expected a list of instances, found {type(instances).__name__}")
    people = []
    for i, inst in enumerate(instances):
        if not isinstance(inst, dict) or "keypoints" not in inst:
            raise KeypointFormatError(f"{source}: instance {i} has no 'keypoints'")
        try:
            kp = np.asarray(inst["keypoints"], dtype=np.float32)
            scores = inst.get("keypoint_scores")
            scores = None if scores is None else np.asarray(scores, dtype=np.float32).reshape(-1)
        except (TypeError, ValueError):
            raise KeypointFormatError(f"{source}: instance {i} has non-numeric or ragged keypoints") from None
        if kp.ndim == 3 and kp.shape[0] == 1:
            kp = kp[0]
        if kp.ndim != 2 or kp.shape[1] not in (2, 3):
            raise KeypointFormatError(f"{source}: instance {i} keypoints have shape {kp.shape}, expected (K, 2) "
                                      f"with keypoint_scores (K,), or (K, 3)")
        if scores is None:
            if kp.shape[1] != 3:
                raise KeypointFormatError(f"{source}: instance {i} has (K, 2) keypoints but no keypoint_scores")
            scores = kp[:, 2]
        lay = layout or layout_for_count(len(kp), source)
        k = len(get_layout(lay))
        if len(kp) != k or len(scores) != k:
            raise KeypointFormatError(f"{source}: instance {i} has {len(kp)} keypoints and {len(scores)} scores, "
                                      f"layout {lay} expects {k}")
        conf = confidence_floor(scores, min_conf)
        if not (conf > 0).any():
            note_unusable()
            continue
        score = inst.get("bbox_score", inst.get("score"))
        score = np.asarray(score, dtype=np.float32).reshape(-1)[0] if score is not None else None
        people.append(Keypoints2D(lay, kp[:, :2], conf, bbox=_bbox(inst),
                                  score=None if score is None else float(score),
                                  track_id=inst.get("track_id") if isinstance(inst.get("track_id"), int) else None))
    return sort_people(people)


class MMPoseJsonReader(Detector):
    """MMPose predictions from one JSON file or a folder of per-image files.

    Args:
        path: a JSON file or a folder.
        layout: the keypoint layout (default: from the file, see the module docstring).
        min_conf: confidences below this become 0.
    """

    name = "mmpose"

    def __init__(self, path: str | os.PathLike, *, layout: str | None = None, min_conf: float = 0.0):
        self.path = Path(path)
        if not self.path.exists():
            raise InputFileError(f"MMPose predictions {str(self.path)!r} do not exist; check the path")
        self._layout = get_layout(layout).name if layout else None
        self.layout = self._layout or "coco17"
        self.min_conf = float(min_conf)
        self._cache: dict[Path, tuple[object, str | None]] = {}

    def _load(self, f: Path):
        """``(payload, dataset layout)``: payload is a list of instances or a dict frame_id -> list."""
        if f not in self._cache:
            data = load_json(f)
            with malformed(f, "MMPose prediction file"):
                self._cache[f] = self._index(f, data)
        return self._cache[f]

    @staticmethod
    def _index(f: Path, data):
        """``(payload, dataset layout)`` of a parsed document (see :meth:`_load`)."""
        lay = None
        if isinstance(data, dict):
            meta = data.get("meta_info") or {}
            ds = str(meta.get("dataset_name", "")).lower() if isinstance(meta, dict) else ""
            lay = DATASET_LAYOUTS.get(ds)
            if "instance_info" in data:
                data = data["instance_info"]
            elif "instances" in data:
                data = data["instances"]
            elif "predictions" in data:  # MMPoseInferencer results dict: batches of instance lists
                preds = data["predictions"]
                data = preds[0] if isinstance(preds, list) and len(preds) == 1 else preds
            else:
                raise KeypointFormatError(f"{f}: not an MMPose prediction file (expected a list of instances, "
                                          f"or an object with 'instance_info' or 'instances')")
        if isinstance(data, list) and data and isinstance(data[0], dict) and "frame_id" in data[0]:
            frames = {}
            for e in data:
                if not isinstance(e, dict) or "frame_id" not in e:
                    raise KeypointFormatError(f"{f}: instance_info mixes frames and instances")
                frames[int(e["frame_id"])] = e.get("instances", [])
            data = frames
        elif isinstance(data, list) and data and all(isinstance(e, list) for e in data):
            data = dict(enumerate(data))  # a list of per-frame instance lists, frame 0 first
        elif not isinstance(data, list):
            raise KeypointFormatError(f"{f}: not an MMPose prediction file (expected a list of instances)")
        return data, lay

    def _parse(self, instances, dataset_layout, source) -> list[Keypoints2D]:
        with malformed(source, "MMPose prediction file"):
            people = parse_mmpose_instances(instances, self._layout or dataset_layout, source, min_conf=self.min_conf)
        if people:
            self.layout = people[0].layout
        return people

    def detect_frame(self, frame_id: int, file: str | os.PathLike | None = None) -> list[Keypoints2D]:
        """People of frame ``frame_id`` in a video-demo file (empty when the frame is absent)."""
        f = Path(file) if file is not None else self.path
        payload, lay = self._load(f)
        if not isinstance(payload, dict):
            raise ConfigError(f"{f} holds one image's instances, not frames; use detect()")
        return self._parse(payload.get(int(frame_id), []), lay, f"{f} frame {frame_id}")

    def detect(self, image: np.ndarray | None = None, *, image_path: str | None = None) -> list[Keypoints2D]:
        if self.path.is_file():
            f = self.path
        else:
            stem = Path(require_image_path(image_path, "MMPose", self.path)).stem
            f = next((self.path / n for n in (f"{stem}.json", f"{stem}_keypoints.json")
                      if (self.path / n).is_file()), None)
            if f is None:
                return []
        payload, lay = self._load(f)
        if isinstance(payload, dict):
            m = re.search(r"(\d+)$", Path(image_path).stem) if image_path else None
            if m is None:
                raise ConfigError(f"{f} holds video frames; name images with their frame number "
                                  f"(frame_000012.jpg) or call detect_frame(frame_id)")
            return self.detect_frame(int(m.group(1)), f)
        return self._parse(payload, lay, str(f))
