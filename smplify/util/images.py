"""Image files: reading (EXIF orientation applied), checking array images, listing a folder.

The bottom layer: every other layer may read images through here (``smplify.api`` for a photo,
the detectors, the video readers), so none of them has to import another for it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smplify.errors import InputFileError, ShapeError

__all__ = ["read_image", "as_bgr", "list_images", "IMAGE_EXTENSIONS"]

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff", ".jp2", ".pgm", ".ppm")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as ``(H, W, 3)`` uint8 BGR (grey and RGBA images are converted).

    Raises:
        InputFileError: the file is missing, is not a file, or cannot be decoded as an image.
    """
    import cv2

    p = Path(path)
    if not p.exists():
        raise InputFileError(f"image {str(p)!r} does not exist; check the path")
    if not p.is_file():
        raise InputFileError(f"image {str(p)!r} is not a file")
    try:
        data = np.fromfile(str(p), dtype=np.uint8)  # also works with non-ASCII paths on Windows
    except OSError as e:
        raise InputFileError(f"cannot read image {str(p)!r}: {e.strerror or e}") from None
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise InputFileError(
            f"cannot decode image {str(p)!r}: the file is empty, corrupt or not an image format "
            f"OpenCV reads ({', '.join(IMAGE_EXTENSIONS)})")
    return img


def as_bgr(image: np.ndarray) -> np.ndarray:
    """``image`` as ``(H, W, 3)`` uint8 BGR: grey ``(H, W)`` / ``(H, W, 1)`` and BGRA are converted.

    Raises:
        ShapeError: any other shape or a non-uint8 dtype.
    """
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ShapeError(f"image has dtype {img.dtype}, expected uint8 (as cv2.imread returns)")
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4):
        raise ShapeError(f"image has shape {img.shape}, expected (H, W, 3) BGR")
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    elif img.shape[2] == 4:
        img = img[:, :, :3]
    return np.ascontiguousarray(img)


def list_images(folder: str | os.PathLike) -> list[Path]:
    """The image files directly inside ``folder`` (by extension, case-insensitive), sorted by name."""
    return sorted(p for p in Path(folder).iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS)
