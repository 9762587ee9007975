"""Users' 3D keypoints (a lifter's output, a mocap export) from a file, to attach to the 2D people.

JSON (``.json``), one file for all images::

    {"format": "smplify-keypoints3d", "version": 1,
     "layout": "h36m17",             # any layout name of smplify.keypoints.layouts
     "frame": "camera_axes",         # "camera", "camera_axes" or "unknown" (smplify.keypoints.points3d)
     "units": "m",                   # "m", "cm" or "mm"
     "images": {
       "photo.jpg": [                # image file name or stem; a video frame's index as "000012"
         {"xyz": [[x, y, z], ...],   # K points of the layout
          "conf": [c, ...],          # optional, K values in [0, 1] (default 1; 0 = missing)
          "bbox": [x0, y0, x1, y1]}  # optional: the person's box in pixels, to match the 2D people
       ]}}

A point may be ``null`` (missing). NPY (``.npy``): an array ``(K, 3|4)`` (one person),
``(P, K, 3|4)`` (people of one image) or ``(F, P, K, 3|4)`` (frame ``f`` of a video, or the
``f``-th image in name order), the 4th column a confidence; the caller names the layout,
frame and units (``read_keypoints3d(path, layout="h36m17")``).

The entries of one image are matched to its 2D people (:func:`attach_points3d`) by box overlap
where they have a ``bbox``, else in order (the 2D people are largest first). A malformed file
raises :class:`~smplify.errors.KeypointFormatError` with one line naming the file and the fix.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from smplify.errors import InputFileError, KeypointFormatError, LayoutError
from smplify.keypoints import Keypoints2D, Keypoints3D, get_layout
from smplify.keypoints.points3d import FRAMES
from smplify.detectors.json_util import malformed

__all__ = ["Keypoints3DEntry", "Keypoints3DFile", "read_keypoints3d", "attach_points3d", "FORMAT_NAME"]

FORMAT_NAME = "smplify-keypoints3d"
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


@dataclasses.dataclass(frozen=True)
class Keypoints3DEntry:
    """One person's 3D points from a file, with the box (pixels) that identifies them, if given."""

    points: Keypoints3D
    bbox: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class Keypoints3DFile:
    """A read file: ``by_key`` maps an image name/stem or a frame index (``"000012"``) to its
    entries; ``by_index`` lists them by position (NPY files and ``for_frame``)."""

    path: Path
    by_key: dict
    by_index: list

    def for_image(self, image_path: str | os.PathLike | None, index: int | None = None) -> list[Keypoints3DEntry]:
        """The entries of an image (by file name, then stem), or of position ``index``."""
        if image_path is not None:
            p = Path(image_path)
            for key in (p.name, p.stem):
                if key in self.by_key:
                    return self.by_key[key]
        if index is not None:
            key = f"{index:06d}"
            if key in self.by_key:
                return self.by_key[key]
            if 0 <= index < len(self.by_index):
                return self.by_index[index]
        return []


def _fail(path, msg: str):
    raise KeypointFormatError(f"3D keypoint file {str(path)!r}: {msg}")


def _entry(path, layout: str, frame: str, scale: float, xyz, conf, bbox, where: str) -> Keypoints3DEntry:
    k = len(get_layout(layout))
    try:
        arr = np.array([[np.nan] * 3 if p is None else p for p in xyz], dtype=np.float64)
    except (TypeError, ValueError):
        _fail(path, f"{where}: xyz must be a list of [x, y, z] numbers (or null)")
    if arr.shape != (k, 3):
        _fail(path, f"{where}: xyz has shape {list(arr.shape)}, layout {layout} needs [{k}, 3]")
    c = np.ones(k) if conf is None else np.asarray([0.0 if v is None else v for v in conf], np.float64)
    if c.shape != (k,):
        _fail(path, f"{where}: conf has {c.size} values, layout {layout} needs {k}")
    box = None if bbox is None else np.asarray(bbox, np.float32).reshape(-1)
    if box is not None and box.shape != (4,):
        _fail(path, f"{where}: bbox must be [x0, y0, x1, y1]")
    return Keypoints3DEntry(Keypoints3D(layout, arr * scale, c, frame=frame, source="file"), box)


def _settings(path, layout, frame, units) -> tuple[str, str, float]:
    if not isinstance(layout, str) or not isinstance(frame, str) or not isinstance(units, str):
        _fail(path, "layout, frame and units must be strings")
    try:
        lay = get_layout(layout).name
    except LayoutError as e:
        _fail(path, str(e))
    if frame not in FRAMES:
        _fail(path, f"frame {frame!r} must be one of {', '.join(FRAMES)}")
    if units not in _UNITS:
        _fail(path, f"units {units!r} must be one of {', '.join(_UNITS)}")
    return lay, frame, _UNITS[units]


def _read_json(path: Path) -> Keypoints3DFile:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise InputFileError(f"cannot read 3D keypoint file {str(path)!r}: {e}") from None
    except json.JSONDecodeError as e:
        _fail(path, f"not valid JSON ({e.msg}, line {e.lineno}); see smplify.detectors.keypoints3d_file for the format")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME or not isinstance(doc.get("images"), dict):
        _fail(path, f'needs {{"format": "{FORMAT_NAME}", "layout": ..., "images": {{...}}}}; '
                    f"see smplify.detectors.keypoints3d_file for the format")
    if "layout" not in doc:
        _fail(path, 'has no "layout" (the layout name of its points, e.g. "h36m17")')
    with malformed(path, "3D keypoint file"):
        return _entries(path, doc)


def _entries(path: Path, doc: dict) -> Keypoints3DFile:
    """The people of a parsed 3D keypoint JSON document."""
    lay, frame, scale = _settings(path, doc["layout"], doc.get("frame", "unknown"), doc.get("units", "m"))
    by_key, by_index = {}, []
    for key in sorted(doc["images"]):
        people = doc["images"][key]
        if not isinstance(people, list):
            _fail(path, f"images[{key!r}] must be a list of people")
        entries = []
        for i, person in enumerate(people):
            if not isinstance(person, dict) or "xyz" not in person:
                _fail(path, f"images[{key!r}][{i}] needs an \"xyz\" list")
            entries.append(_entry(path, lay, frame, scale, person["xyz"], person.get("conf"),
                                  person.get("bbox"), f"images[{key!r}][{i}]"))
        by_key[str(key)] = entries
        by_index.append(entries)
    return Keypoints3DFile(path, by_key, by_index)


def _read_npy(path: Path, layout, frame, units) -> Keypoints3DFile:
    if layout is None:
        _fail(path, "an NPY file does not name its layout; pass layout= (e.g. layout='h36m17')")
    lay, frame, scale = _settings(path, layout, frame, units)
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 -- a corrupt header raises OSError, ValueError, EOFError, TokenError...
        raise InputFileError(f"cannot read 3D keypoint file {str(path)!r}: {type(e).__name__}: {e}") from None
    k = len(get_layout(lay))
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        _fail(path, f"holds an array of dtype {arr.dtype}, expected numbers")
    if arr.ndim < 2 or arr.ndim > 4 or arr.shape[-2:] not in ((k, 3), (k, 4)):
        _fail(path, f"has shape {list(arr.shape)}; layout {lay} needs (K, 3|4), (P, K, 3|4) or "
                    f"(F, P, K, 3|4) with K = {k}")
    while arr.ndim < 4:
        arr = arr[None]
    frames = []
    for f in range(arr.shape[0]):
        people = []
        for p in arr[f]:
            conf = p[:, 3] if p.shape[1] == 4 else np.ones(k)
            people.append(Keypoints3DEntry(Keypoints3D(lay, p[:, :3] * scale, conf, frame=frame, source="file")))
        frames.append(people)
    return Keypoints3DFile(path, {}, frames)


def read_keypoints3d(path: str | os.PathLike, *, layout: str | None = None, frame: str = "unknown",
                     units: str = "m") -> Keypoints3DFile:
    """Read a 3D keypoint file (JSON or NPY, see the module docstring).

    ``layout``, ``frame`` and ``units`` apply to NPY files (JSON files name their own).
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"3D keypoint file {str(p)!r} does not exist; check the path")
    if p.suffix.lower() == ".json":
        return _read_json(p)
    if p.suffix.lower() == ".npy":
        return _read_npy(p, layout, frame, units)
    _fail(p, "is neither .json nor .npy; see smplify.detectors.keypoints3d_file for the formats")


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def attach_points3d(people: list[Keypoints2D], entries: list[Keypoints3DEntry]) -> list[Keypoints2D]:
    """``people`` carrying the file's 3D points (converted to each person's layout by joint name).

    Entries with a ``bbox`` go to the person whose box overlaps theirs most (IoU > 0.3, one each,
    Hungarian); entries without one are taken in order by the people left, largest first. A
    person without an entry keeps the points it had.
    """
    from scipy.optimize import linear_sum_assignment

    out = list(people)
    boxed = [i for i, e in enumerate(entries) if e.bbox is not None]
    free_people = list(range(len(out)))
    if boxed and out:
        cost = np.array([[1.0 - (_iou(entries[i].bbox, p.bbox) if p.bbox is not None else 0.0) for p in out]
                         for i in boxed])
        for r, c in zip(*linear_sum_assignment(cost)):
            if cost[r, c] < 0.7:
                out[c] = out[c].with_points3d(entries[boxed[r]].points)
                free_people.remove(c)
    rest = [e for e in entries if e.bbox is None]
    for j, e in zip(free_people, rest):
        out[j] = out[j].with_points3d(e.points)
    return out
