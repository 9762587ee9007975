"""`PersonMask`: where one person is visible in one image, as a probability map over a box.

Carried beside the 2D keypoints (``Keypoints2D.mask``) for the silhouette term and for
``mask.png``. Sources: the BlazePose landmark model's segmentation of the person's ROI
(``"blazepose_roi"``), that split by the whole-image selfie segmentation
(``"blazepose_roi+selfie"``), and users' files (``"user"``; see
:mod:`smplify.detectors.user_masks`).

The map covers only the person's box so that a small person in a large image costs little:
``prob[i, j]`` is the probability that image pixel ``(row y0 + i, column x0 + j)`` shows this
person (and not someone in front of them). Pixels outside the box have probability 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.errors import ShapeError

__all__ = ["PersonMask"]


@dataclasses.dataclass(frozen=True, eq=False)
class PersonMask:
    """One person's mask in one image.

    Attributes:
        prob: ``(h, w)`` float32 probabilities in ``[0, 1]`` over the box.
        offset: ``(x0, y0)`` integer pixel indices of ``prob[0, 0]`` in the image (>= 0).
        image_size: ``(H, W)`` of the image, in pixels; the box lies inside it.
        source: where it came from (see the module docstring).
    """

    prob: np.ndarray
    offset: tuple[int, int]
    image_size: tuple[int, int]
    source: str = "unknown"

    def __post_init__(self) -> None:
        prob = np.asarray(self.prob, dtype=np.float32)
        if prob.ndim != 2:
            raise ShapeError(f"PersonMask.prob must be (h, w), got shape {prob.shape}")
        x0, y0 = (int(v) for v in self.offset)
        hh, ww = (int(v) for v in self.image_size)
        if x0 < 0 or y0 < 0 or y0 + prob.shape[0] > hh or x0 + prob.shape[1] > ww:
            raise ShapeError(f"PersonMask box at ({x0}, {y0}) of {prob.shape[1]}x{prob.shape[0]} px "
                             f"does not fit the {ww}x{hh} image")
        prob = np.clip(np.nan_to_num(prob, nan=0.0), 0.0, 1.0).astype(np.float32)
        prob.setflags(write=False)
        object.__setattr__(self, "prob", prob)
        object.__setattr__(self, "offset", (x0, y0))
        object.__setattr__(self, "image_size", (hh, ww))

    @classmethod
    def from_full(cls, prob: np.ndarray, source: str = "unknown", *, pad: int = 2) -> "PersonMask":
        """From an ``(H, W)`` probability (or boolean) map of the whole image, cropped to its
        non-zero box (plus ``pad`` pixels); an all-zero map gives a 0x0 box at the origin."""
        full = np.asarray(prob, dtype=np.float32)
        if full.ndim != 2:
            raise ShapeError(f"PersonMask.from_full needs an (H, W) map, got shape {full.shape}")
        rows, cols = np.nonzero(full > 0)
        if rows.size == 0:
            return cls(np.zeros((0, 0), np.float32), (0, 0), full.shape, source)
        y0, y1 = max(rows.min() - pad, 0), min(rows.max() + 1 + pad, full.shape[0])
        x0, x1 = max(cols.min() - pad, 0), min(cols.max() + 1 + pad, full.shape[1])
        return cls(full[y0:y1, x0:x1], (int(x0), int(y0)), full.shape, source)

    @property
    def box(self) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` pixel-index box of :attr:`prob` (x1, y1 exclusive)."""
        x0, y0 = self.offset
        return x0, y0, x0 + self.prob.shape[1], y0 + self.prob.shape[0]

    def full(self) -> np.ndarray:
        """``(H, W)`` float32 probabilities over the whole image."""
        out = np.zeros(self.image_size, np.float32)
        x0, y0, x1, y1 = self.box
        out[y0:y1, x0:x1] = self.prob
        return out

    def binary(self, threshold: float = 0.5) -> np.ndarray:
        """``(H, W)`` bool: probability above ``threshold``."""
        return self.full() > threshold

    def area(self, threshold: float = 0.5) -> int:
        """Number of pixels above ``threshold``."""
        return int((self.prob > threshold).sum())

    def iou(self, other: np.ndarray, threshold: float = 0.5) -> float:
        """Intersection over union with an ``(H, W)`` boolean mask (0 when both are empty)."""
        a, b = self.binary(threshold), np.asarray(other, bool)
        if a.shape != b.shape:
            raise ShapeError(f"PersonMask.iou: masks of shapes {a.shape} and {b.shape}")
        union = int((a | b).sum())
        return float((a & b).sum()) / union if union else 0.0
