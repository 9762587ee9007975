"""Person masks from the bundled models: BlazePose's ROI segmentation, split by the selfie model.

- ``"roi"``: the landmark model's segmentation head (``pose_landmark_segmentation.onnx``, split
  off ``pose_landmark_full.onnx`` so that it runs only when asked for) gives a 256x256 sigmoid
  map of the person's ROI; it is warped back to image pixels (the inverse of the ROI crop).
  Where the ROIs of several people overlap, a pixel belongs to the person whose map is
  highest there (each person's map sees everyone in its crop as "person").
- ``"roi+selfie"``: the mean of that map and mediapipe's selfie segmentation
  (``selfie_segmentation.onnx``, 256x256) of the same ROI crop. On the shared COCO photos the
  mean beats either model alone and their product or maximum (``bench_masks.py``; figures in
  ``docs/benchmarks.md``). The selfie model run on the whole letterboxed image instead finds
  little of anyone smaller than a selfie.

Each map is a probability (see :class:`~smplify.keypoints.PersonMask`); ``PersonMask.binary()``
thresholds it at 0.5.
"""

from __future__ import annotations

import cv2
import numpy as np

from smplify.detectors.blazepose_roi import Roi, crop
from smplify.detectors.bundled_models import load_bundled_model
from smplify.keypoints import PersonMask

__all__ = ["SEGMENTATION_HEAD_FILE", "SELFIE_FILE", "person_masks", "roi_map_to_image", "assign_pixels",
           "SelfieSegmenter", "segmentation_head"]

SEGMENTATION_HEAD_FILE = "pose_landmark_segmentation.onnx"
SELFIE_FILE = "selfie_segmentation.onnx"
_N = 256


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80.0, 80.0)))


def segmentation_head(features: dict, num_threads: int = 0) -> np.ndarray:
    """``(256, 256)`` person probability of one landmark-model ROI from its intermediate tensors."""
    sess = load_bundled_model(SEGMENTATION_HEAD_FILE, num_threads)
    feeds = {i.name: features[i.name] for i in sess.get_inputs()}
    return _sigmoid(sess.run(None, feeds)[0].reshape(_N, _N)).astype(np.float32)


class SelfieSegmenter:
    """mediapipe's selfie segmentation (general, 256x256 input) on ROI crops."""

    def __init__(self, num_threads: int = 0) -> None:
        self._sess = load_bundled_model(SELFIE_FILE, num_threads)
        self._in = self._sess.get_inputs()[0].name

    def on_roi(self, rgb: np.ndarray, roi: Roi) -> np.ndarray:
        """``(256, 256)`` person probability of the ``roi`` crop of an ``(H, W, 3)`` uint8 RGB image."""
        x = crop(rgb, roi, _N, border="zero").astype(np.float32)[None] * (1.0 / 255.0)
        return self._sess.run(None, {self._in: x})[0].reshape(_N, _N).astype(np.float32)


def roi_map_to_image(prob: np.ndarray, roi: Roi, image_size: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """Warp an ``(n, n)`` map of the ``roi`` crop back to the image, over the ROI's box only.

    Returns ``(map (h, w) float32, (x0, y0))``: the part of the image the ROI covers (clipped to
    the image) and its offset. The warp is the exact inverse of :func:`crop` (same pixel
    convention), bilinear; pixels the crop does not cover get 0.
    """
    n = prob.shape[0]
    hh, ww = image_size
    corners = np.array([[0, 0], [n, 0], [n, n], [0, n]], float)
    lin = roi.linear(n)
    t = np.array([roi.cx, roi.cy]) - lin @ np.array([n / 2.0, n / 2.0])
    pts = corners @ lin.T + t
    x0, y0 = (int(max(np.floor(pts[:, k].min()), 0)) for k in (0, 1))
    x1, y1 = int(min(np.ceil(pts[:, 0].max()), ww)), int(min(np.ceil(pts[:, 1].max()), hh))
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 0), np.float32), (0, 0)
    m = np.hstack([lin, (t - np.array([x0, y0]))[:, None]])  # crop index -> box index
    out = cv2.warpAffine(prob.astype(np.float32), m, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out, (x0, y0)


def assign_pixels(maps: list[tuple[np.ndarray, tuple[int, int]]], image_size: tuple[int, int],
                  source: str) -> list[PersonMask]:
    """Per-person masks from overlapping per-person maps: each pixel kept only by the person
    whose map is highest there (ties keep the earlier person)."""
    hh, ww = image_size
    best = np.zeros((hh, ww), np.float32)
    owner = np.full((hh, ww), -1, np.int32)
    for i, (m, (x0, y0)) in enumerate(maps):
        if m.size == 0:
            continue
        sl = (slice(y0, y0 + m.shape[0]), slice(x0, x0 + m.shape[1]))
        better = m > best[sl]
        best[sl] = np.where(better, m, best[sl])
        owner[sl] = np.where(better, i, owner[sl])
    out = []
    for i, (m, (x0, y0)) in enumerate(maps):
        if m.size == 0:
            out.append(PersonMask(np.zeros((0, 0), np.float32), (0, 0), image_size, source))
            continue
        sl = (slice(y0, y0 + m.shape[0]), slice(x0, x0 + m.shape[1]))
        out.append(PersonMask(np.where(owner[sl] == i, m, 0.0), (x0, y0), image_size, source))
    return out


def person_masks(detector, rgb: np.ndarray, passes: list, source: str) -> list[PersonMask]:
    """One :class:`PersonMask` per landmark pass (the people a :class:`BlazePoseDetector` kept).

    Args:
        detector: the BlazePose detector (for its thread count).
        rgb: ``(H, W, 3)`` uint8 RGB image.
        passes: :class:`~smplify.detectors.blazepose.LandmarkPass` per person.
        source: ``"roi"`` or ``"roi+selfie"`` (see the module docstring).
    """
    size = rgb.shape[:2]
    selfie = SelfieSegmenter(detector.num_threads) if source == "roi+selfie" else None
    maps = []
    for lp in passes:
        prob = segmentation_head(lp.features, detector.num_threads)
        if selfie is not None:
            prob = 0.5 * (prob + selfie.on_roi(rgb, lp.roi))
        maps.append(roi_map_to_image(prob, lp.roi, size))
    return assign_pixels(maps, size, "blazepose_" + source)
