"""The `Detector` interface every 2D keypoint source implements.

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
import contextlib
import contextvars
from collections.abc import Iterable

import numpy as np

from smplify.keypoints import Keypoints2D

# Image reading lives in the bottom layer (smplify.util.images); re-exported for existing imports.
from smplify.util.images import IMAGE_EXTENSIONS, as_bgr, list_images, read_image  # noqa: F401

__all__ = ["Detector", "read_image", "as_bgr", "sort_people", "IMAGE_EXTENSIONS", "list_images",
           "note_unusable", "counting_unusable"]

# Keypoint-file readers drop person entries with no usable point (every coordinate NaN/inf or every
# confidence 0); they report each drop here so a caller can tell "the file lists nobody" from
# "the file lists people, none usable" (smplify.errors.NoUsableKeypointsError).
_UNUSABLE: contextvars.ContextVar[list | None] = contextvars.ContextVar("smplify_unusable", default=None)


def note_unusable(n: int = 1) -> None:
    """Record ``n`` person entries dropped for having no usable keypoint (no-op outside a count)."""
    box = _UNUSABLE.get()
    if box is not None and n:
        box[0] += n


@contextlib.contextmanager
def counting_unusable():
    """Count :func:`note_unusable` calls in this block: yields a one-item list holding the count."""
    box = [0]
    token = _UNUSABLE.set(box)
    try:
        yield box
    finally:
        _UNUSABLE.reset(token)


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


def _box_area(kp: Keypoints2D) -> float:
    if kp.bbox is None:
        return 0.0
    x0, y0, x1, y1 = (float(v) for v in kp.bbox)
    return max(x1 - x0, 0.0) * max(y1 - y0, 0.0)


def sort_people(people: Iterable[Keypoints2D]) -> list[Keypoints2D]:
    """People sorted largest first by bounding-box area (stable for ties)."""
    return sorted(people, key=_box_area, reverse=True)
