"""The `Detector` interface every 2D keypoint source implements, and image reading.

A detector turns one image into a list of people, each a
:class:`~smplify.keypoints.Keypoints2D` in pixels (x right, y down, origin at the top-left corner
of the top-left pixel). Bundled networks (BlazePose), ONNX files given by path and annotation
readers (OpenPose JSON, COCO JSON, CSV, ...) all implement it, so the fitter never cares where the
keypoints came from.

Annotation readers ignore the pixels and look the image up by ``image_path`` (its file name or
stem); an image they hold no entry for gives an empty list, exactly like a photo with nobody in
it. Third-party detectors may subclass :class:`Detector` or just provide the same three members
(``name``, ``layout``, ``detect``).
"""

from __future__ import annotations

import abc
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from smplify.errors import InputFileError
from smplify.keypoints import Keypoints2D

__all__ = ["Detector", "read_image", "as_bgr", "sort_people", "IMAGE_EXTENSIONS", "list_images"]

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff", ".jp2", ".pgm", ".ppm")


class Detector(abc.ABC):
    """A source of 2D keypoints for images.

    Attributes:
        name: short name for messages and file metadata, e.g. ``"blazepose"``, ``"coco"``.
        layout: the layout of the keypoints it returns (a name from
            :mod:`smplify.keypoints.layouts`). Readers whose files may hold several layouts
            (OpenPose JSON with or without hands) give the most common one here; every returned
            :class:`Keypoints2D` carries its own ``layout``.
    """

    name: str = "detector"
    layout: str = "coco17"

    @abc.abstractmethod
    def detect(self, image: np.ndarray | None, *, image_path: str | None = None) -> list[Keypoints2D]:
        """Find the people in one image.

        Args:
            image: ``(H, W, 3)`` uint8 BGR image as returned by :func:`read_image` /
                ``cv2.imread``. Annotation readers accept ``None``.
            image_path: the image's file path; annotation readers match their entries to it.
        Returns:
            one :class:`Keypoints2D` per person, largest person (bounding-box area) first; an
            empty list when there is nobody (or no annotation for this image).
        """

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, layout={self.layout!r})"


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
    from smplify.errors import ShapeError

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


def _box_area(kp: Keypoints2D) -> float:
    if kp.bbox is None:
        return 0.0
    x0, y0, x1, y1 = (float(v) for v in kp.bbox)
    return max(x1 - x0, 0.0) * max(y1 - y0, 0.0)


def sort_people(people: Iterable[Keypoints2D]) -> list[Keypoints2D]:
    """People sorted largest first by bounding-box area (stable for ties)."""
    return sorted(people, key=_box_area, reverse=True)
