"""Read plain keypoint arrays (CSV or NPY of ``x, y, conf``) with a named layout.

- CSV: one keypoint per row, ``x, y, conf`` in pixels (K rows for one person, P*K rows for P
  people, person after person), or one person per row with ``3 * K`` values. A first line that
  is not numbers is a header and skipped; ``#`` lines are comments; empty fields, ``nan`` and
  ``NaN`` mean a missing point (confidence 0).
- NPY: an array of shape ``(K, 3)`` or ``(P, K, 3)``.

``K`` is the number of points of the layout, which the caller must name (``layout="coco17"``).
A file whose number of values does not fit raises :class:`KeypointFormatError` saying how many
were found and what the layout expects. The reader is built on one file (used for every image)
or a folder, where ``photo.jpg`` reads ``photo.csv`` / ``photo.npy`` (or
``photo_keypoints.csv`` / ``.npy``); an image without a file gives an empty list.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from smplify.detectors.base import Detector, sort_people, note_unusable
from smplify.detectors.json_util import confidence_floor, require_image_path
from smplify.errors import ConfigError, InputFileError, KeypointFormatError
from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["ArrayKeypointsReader", "read_keypoint_array"]


def _read_csv(path: Path) -> list[list[float]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputFileError(f"cannot read keypoint file {str(path)!r}: {e}") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    dialect = csv.excel_tab if lines and "\t" in lines[0] and "," not in lines[0] else csv.excel
    rows = []
    for n, fields in enumerate(csv.reader(lines, dialect)):
        if len(fields) == 1 and ";" in fields[0]:
            fields = fields[0].split(";")
        if len(fields) == 1 and " " in fields[0].strip():
            fields = fields[0].split()
        vals = []
        for f in fields:
            f = f.strip()
            try:
                vals.append(float(f) if f else float("nan"))
            except ValueError:
                vals = None
                break
        if vals is None:
            if n == 0 and not rows:
                continue  # header
            raise KeypointFormatError(f"{path}: row {n + 1} holds non-numeric values {fields!r}; "
                                      f"each row must be x, y, conf numbers")
        rows.append(vals)
    return rows


def read_keypoint_array(path: str | os.PathLike, layout: str, kind: str | None = None) -> np.ndarray:
    """The ``(P, K, 3)`` float32 array of ``x, y, conf`` in a CSV or NPY file.

    Raises:
        KeypointFormatError: the number of values does not fit ``layout``.
    """
    path = Path(path)
    kind = (kind or path.suffix.lstrip(".")).lower()
    k = len(get_layout(layout))
    lay = get_layout(layout).name
    if kind == "npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as e:  # noqa: BLE001 -- a corrupt header raises OSError, ValueError, EOFError, TokenError...
            raise KeypointFormatError(f"{path}: not a readable .npy array ({type(e).__name__}: {e})") from None
        if not np.issubdtype(arr.dtype, np.number):
            raise KeypointFormatError(f"{path}: array of dtype {arr.dtype}, expected numbers")
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3 or arr.shape[1:] != (k, 3):
            raise KeypointFormatError(f"{path}: array has shape {arr.shape}, layout {lay} expects ({k}, 3) or "
                                      f"(P, {k}, 3) of x, y, conf")
        return arr.astype(np.float32)
    if kind != "csv":
        raise ConfigError(f"{path}: unknown keypoint array kind {kind!r}; use .csv or .npy")
    rows = _read_csv(path)
    if not rows:
        return np.zeros((0, k, 3), np.float32)
    widths = {len(r) for r in rows}
    if widths == {3}:
        if len(rows) % k:
            raise KeypointFormatError(f"{path}: {len(rows)} rows of x, y, conf, layout {lay} expects {k} rows "
                                      f"per person (a multiple of {k})")
        return np.array(rows, np.float32).reshape(-1, k, 3)
    if widths == {3 * k}:
        return np.array(rows, np.float32).reshape(-1, k, 3)
    bad = next(i for i, r in enumerate(rows) if len(r) not in (3, 3 * k))
    raise KeypointFormatError(f"{path}: row {bad + 1} has {len(rows[bad])} values, layout {lay} expects 3 "
                              f"(x, y, conf per keypoint, {k} rows per person) or {3 * k} (one person per row)")


class ArrayKeypointsReader(Detector):
    """Keypoints from CSV / NPY arrays of ``x, y, conf`` (see the module docstring).

    Args:
        path: a ``.csv`` / ``.npy`` file or a folder of them.
        layout: the layout name of the rows (required).
        kind: ``"csv"`` or ``"npy"`` (default: the file extension).
        min_conf: confidences below this become 0.
    """

    name = "array"

    def __init__(self, path: str | os.PathLike, *, layout: str, kind: str | None = None, min_conf: float = 0.0):
        self.path = Path(path)
        if not self.path.exists():
            raise InputFileError(f"keypoint array {str(self.path)!r} does not exist; check the path")
        self.layout = get_layout(layout).name
        self.kind = kind
        self.name = kind or "array"
        self.min_conf = float(min_conf)
        self._cache: dict[Path, list[Keypoints2D]] = {}

    def _file_for(self, image_path: str | None) -> Path | None:
        if self.path.is_file():
            return self.path
        stem = Path(require_image_path(image_path, "CSV/NPY", self.path)).stem
        exts = [f".{self.kind}"] if self.kind else [".csv", ".npy"]
        for name in (stem, f"{stem}_keypoints"):
            for e in exts:
                if (self.path / f"{name}{e}").is_file():
                    return self.path / f"{name}{e}"
        return None

    def detect(self, image: np.ndarray | None = None, *, image_path: str | None = None) -> list[Keypoints2D]:
        f = self._file_for(image_path)
        if f is None:
            return []
        if f not in self._cache:
            arr = read_keypoint_array(f, self.layout, self.kind if self.path.is_file() else None)
            people = []
            for p in arr:
                conf = confidence_floor(np.where(np.isfinite(p[:, :2]).all(axis=1), p[:, 2], 0.0), self.min_conf)
                if (conf > 0).any():
                    people.append(Keypoints2D(self.layout, p[:, :2], conf))
            self._cache[f] = (sort_people(people), len(arr) - len(people))
        people, dropped = self._cache[f]
        note_unusable(dropped)
        return list(people)
