"""BlazePose person detector post-processing: SSD anchors, box/keypoint decoding, weighted NMS.

Written from the options mediapipe 0.10.21 uses for ``pose_detection.tflite``
(SsdAnchorsCalculator, TensorsToDetectionsCalculator, NonMaxSuppressionCalculator). All
coordinates here are normalised to the 224x224 letterboxed detector input: x right, y down,
(0, 0) the top-left corner, (1, 1) the bottom-right corner.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import numpy as np

__all__ = ["SsdAnchorOptions", "POSE_DETECTOR_ANCHORS", "ssd_anchors", "decode_detections",
           "weighted_nms", "box_iou"]


@dataclasses.dataclass(frozen=True)
class SsdAnchorOptions:
    """The SSD anchor layout of a mediapipe detector (defaults: the BlazePose detector)."""

    input_size: int = 224
    num_layers: int = 5
    min_scale: float = 0.1484375
    max_scale: float = 0.75
    strides: tuple[int, ...] = (8, 16, 32, 32, 32)
    aspect_ratios: tuple[float, ...] = (1.0,)
    anchor_offset: float = 0.5
    interpolated_scale_aspect_ratio: float = 1.0
    fixed_anchor_size: bool = True


POSE_DETECTOR_ANCHORS = SsdAnchorOptions()


def _scale(opts: SsdAnchorOptions, layer: int) -> float:
    if opts.num_layers == 1:
        return (opts.min_scale + opts.max_scale) * 0.5
    return opts.min_scale + (opts.max_scale - opts.min_scale) * layer / (opts.num_layers - 1.0)


@lru_cache(maxsize=8)
def ssd_anchors(opts: SsdAnchorOptions = POSE_DETECTOR_ANCHORS) -> np.ndarray:
    """``(N, 4)`` float32 anchors ``(x_center, y_center, w, h)``, normalised; N = 2254 for BlazePose.

    Consecutive layers with the same stride share one feature map, their anchors interleaved
    per cell (as mediapipe's SsdAnchorsCalculator orders them, which the model's outputs follow).
    """
    out = []
    layer = 0
    while layer < opts.num_layers:
        sizes = []
        last = layer
        while last < opts.num_layers and opts.strides[last] == opts.strides[layer]:
            scale = _scale(opts, last)
            for ar in opts.aspect_ratios:
                sizes.append((scale * math.sqrt(ar), scale / math.sqrt(ar)))
            if opts.interpolated_scale_aspect_ratio > 0:
                nxt = 1.0 if last == opts.num_layers - 1 else _scale(opts, last + 1)
                s = math.sqrt(scale * nxt)
                ar = opts.interpolated_scale_aspect_ratio
                sizes.append((s * math.sqrt(ar), s / math.sqrt(ar)))
            last += 1
        fm = math.ceil(opts.input_size / opts.strides[layer])
        for y in range(fm):
            for x in range(fm):
                for w, h in sizes:
                    if opts.fixed_anchor_size:
                        w = h = 1.0
                    out.append(((x + opts.anchor_offset) / fm, (y + opts.anchor_offset) / fm, w, h))
        layer = last
    a = np.asarray(out, np.float32)
    a.setflags(write=False)
    return a


def decode_detections(raw_boxes: np.ndarray, raw_scores: np.ndarray, anchors: np.ndarray, *,
                      min_score: float = 0.5, num_keypoints: int = 4, scale: float = 224.0,
                      score_clip: float = 100.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode the detector's raw outputs.

    Args:
        raw_boxes: ``(N, 4 + 2 * num_keypoints)`` regressors, ``(dx, dy, w, h, kx0, ky0, ...)`` in
            input pixels relative to the anchor centre.
        raw_scores: ``(N,)`` or ``(N, 1)`` logits.
        anchors: ``(N, 4)`` from :func:`ssd_anchors`.
    Returns:
        ``(boxes (M, 4) x0 y0 x1 y1, keypoints (M, num_keypoints, 2), scores (M,))``, normalised,
        only the detections whose sigmoid score is ``>= min_score``.
    """
    logits = np.clip(raw_scores.reshape(-1).astype(np.float64), -score_clip, score_clip)
    scores = 1.0 / (1.0 + np.exp(-logits))
    keep = scores >= min_score
    r = raw_boxes.reshape(len(anchors), -1)[keep].astype(np.float32)
    a = anchors[keep]
    cx = r[:, 0] / scale * a[:, 2] + a[:, 0]
    cy = r[:, 1] / scale * a[:, 3] + a[:, 1]
    w = r[:, 2] / scale * a[:, 2]
    h = r[:, 3] / scale * a[:, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    kp = r[:, 4:4 + 2 * num_keypoints].reshape(-1, num_keypoints, 2)
    kp = kp / scale * a[:, None, 2:4] + a[:, None, 0:2]
    return boxes, kp, scores[keep].astype(np.float32)


def box_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one ``(4,)`` box with ``(M, 4)`` boxes, all ``(x0, y0, x1, y1)``."""
    ix = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    iy = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    inter = ix * iy
    area = lambda b: np.clip(b[..., 2] - b[..., 0], 0, None) * np.clip(b[..., 3] - b[..., 1], 0, None)
    union = area(box) + area(boxes) - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def weighted_nms(boxes: np.ndarray, keypoints: np.ndarray, scores: np.ndarray, *,
                 iou_threshold: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted non-maximum suppression (mediapipe's ``WEIGHTED`` algorithm).

    The best-scoring detection and every remaining one overlapping it by IoU > ``iou_threshold``
    form a cluster; the cluster's box and keypoints are the score-weighted mean of its members,
    its score the best member's. Returns the clusters in decreasing score order, same shapes as
    the inputs.
    """
    order = np.argsort(-scores, kind="stable")
    remaining = order
    ob, ok, os_ = [], [], []
    while len(remaining):
        top = remaining[0]
        iou = box_iou(boxes[top], boxes[remaining])
        members = remaining[iou > iou_threshold]
        if len(members) == 0:  # degenerate (zero-area) box: keep it alone
            members = remaining[:1]
        rest = remaining[~np.isin(remaining, members)]
        w = scores[members][:, None]
        ob.append((boxes[members] * w).sum(0) / w.sum())
        ok.append((keypoints[members] * w[:, :, None]).sum(0) / w.sum())
        os_.append(scores[top])
        remaining = rest
    if not ob:
        return (np.zeros((0, 4), np.float32), np.zeros((0,) + keypoints.shape[1:], np.float32),
                np.zeros((0,), np.float32))
    return (np.asarray(ob, np.float32), np.asarray(ok, np.float32), np.asarray(os_, np.float32))
