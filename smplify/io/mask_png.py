"""``mask.png``: the person masks a fit used, as one label PNG per image.

Pixel value 0 is background and ``i + 1`` is the i-th person of ``result.json``'s ``people`` (where
masks overlap, the higher probability wins). A grey-level PNG, so that any image tool opens it
and :func:`smplify.detectors.user_masks.read_user_masks` reads it back as a label mask.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from smplify.errors import ShapeError
from smplify.io.atomic import atomic_write_bytes
from smplify.keypoints import Keypoints2D

__all__ = ["mask_labels", "write_mask_png"]


def mask_labels(people: Sequence[Keypoints2D], image_size: tuple[int, int], threshold: float = 0.5) -> np.ndarray:
    """``(H, W)`` uint8 labels: 0 background, ``i + 1`` where person ``i``'s mask is the highest
    above ``threshold``. People without a mask get no pixels. At most 255 people."""
    h, w = (int(v) for v in image_size)
    best = np.full((h, w), threshold, np.float32)
    labels = np.zeros((h, w), np.uint8)
    for i, p in enumerate(people[:255]):
        if p.mask is None:
            continue
        if p.mask.image_size != (h, w):
            raise ShapeError(f"person {i}'s mask is for a {p.mask.image_size[1]}x{p.mask.image_size[0]} image, "
                             f"not {w}x{h}")
        x0, y0, x1, y1 = p.mask.box
        sl = (slice(y0, y1), slice(x0, x1))
        better = p.mask.prob > best[sl]
        best[sl] = np.where(better, p.mask.prob, best[sl])
        labels[sl] = np.where(better, i + 1, labels[sl])
    return labels


def write_mask_png(path: str | os.PathLike, people: Sequence[Keypoints2D], image_size: tuple[int, int]) -> Path:
    """Write the people's masks to ``path`` as a label PNG (see the module docstring), atomically."""
    import cv2

    ok, buf = cv2.imencode(".png", mask_labels(people, image_size))
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise ShapeError(f"cannot encode the masks of {path} as PNG")
    return atomic_write_bytes(path, buf.tobytes())
