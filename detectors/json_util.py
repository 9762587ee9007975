"""Helpers shared by the annotation readers: JSON loading with useful errors, value checks."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import numpy as np

from smplify.errors import ConfigError, InputFileError, KeypointFormatError

__all__ = ["load_json", "malformed", "as_triplets", "image_key", "require_image_path", "confidence_floor"]


def load_json(path: str | os.PathLike):
    """Parse a JSON file.

    Raises:
        InputFileError: the file is missing or unreadable.
        KeypointFormatError: the file is not valid JSON (the message gives the line and column).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputFileError(f"keypoint file {str(p)!r} does not exist; check the path") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputFileError(f"cannot read keypoint file {str(p)!r}: {e}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise KeypointFormatError(
            f"{p} is not valid JSON: line {e.lineno}, column {e.colno}: {e.msg}; fix or regenerate the file"
        ) from None
    except (ValueError, RecursionError) as e:  # an integer of over 4300 digits; nesting deeper than ~1000
        raise KeypointFormatError(f"{p}: JSON the parser refuses ({type(e).__name__}: {e}); "
                                  f"fix or regenerate the file") from None


# Wrong types deep inside a file that parses (a number where a list belongs, a string for a layout,
# a list as a frame id) surface as these; the readers check what they can name and this catches the rest.
_MALFORMED = (TypeError, ValueError, KeyError, IndexError, AttributeError, RecursionError, OverflowError)


@contextlib.contextmanager
def malformed(path: str | os.PathLike, what: str):
    """Turn a type or value error while reading ``path`` into one :class:`KeypointFormatError`
    naming the file (``what``: the format, e.g. "COCO keypoints file")."""
    try:
        yield
    except _MALFORMED as e:
        raise KeypointFormatError(f"{path}: malformed {what} ({type(e).__name__}: {str(e)[:120]}); "
                                  f"fix or regenerate the file") from None


def as_triplets(values, k: int, *, path: str | os.PathLike, what: str) -> tuple[np.ndarray, np.ndarray]:
    """A flat ``[x0, y0, c0, x1, y1, c1, ...]`` list of ``3 * k`` numbers as ``((k, 2), (k,))``.

    ``None`` or non-numeric entries become NaN (and so confidence 0 in :class:`~smplify.keypoints.Keypoints2D`).

    Raises:
        KeypointFormatError: the list does not hold exactly ``3 * k`` values.
    """
    if not isinstance(values, (list, tuple)):
        raise KeypointFormatError(f"{path}: {what} must be a list of numbers, found {type(values).__name__}")
    if len(values) != 3 * k:
        raise KeypointFormatError(
            f"{path}: {what} has {len(values)} values, expected {3 * k} ({k} keypoints x 3: x, y, confidence); "
            "the file is truncated or of another layout: regenerate it")
    arr = np.array([_num(v) for v in values], dtype=np.float64).reshape(k, 3)
    return arr[:, :2].astype(np.float32), arr[:, 2].astype(np.float32)


def _num(v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return float("nan")
    return float(v)


def image_key(image_path: str | os.PathLike) -> str:
    """The base file name used to match an image to annotations (``a/b/img.jpg`` -> ``img.jpg``)."""
    return os.path.basename(str(image_path).replace("\\", "/"))


def require_image_path(image_path: str | None, reader: str, source: str | os.PathLike) -> str:
    if image_path is None:
        raise ConfigError(f"the {reader} reader for {str(source)!r} matches annotations to images by file name; "
                          f"pass image_path= to detect()")
    return str(image_path)


def confidence_floor(conf: np.ndarray, min_conf: float) -> np.ndarray:
    """``conf`` with every value below ``min_conf`` set to 0 (NaN also becomes 0)."""
    conf = np.nan_to_num(np.asarray(conf, np.float32), nan=0.0)
    return np.where(conf < min_conf, 0.0, conf).astype(np.float32) if min_conf > 0 else conf
