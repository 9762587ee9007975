"""Bottom-up ONNX pose models in the YOLO-pose style (ultralytics YOLOv8/11-pose exports).

The image is letterboxed to the input size (aspect kept, grey 114 padding, centred), normalised
(RGB / 255 by default) and run. The output is ``(N, 5 + 3K, A)`` or ``(N, A, 5 + 3K)`` over A
anchors: box ``cx, cy, w, h`` in input pixels, person score, then K keypoints ``x, y, conf``
(already sigmoid-ed in ultralytics exports). Boxes above the score threshold go through
``cv2.dnn.NMSBoxes``. Exports with NMS built in (``(N, M, 6 + 3K)``: ``x0, y0, x1, y1, score,
class``, keypoints) are read as they are.
"""

from __future__ import annotations

import numpy as np

from smplify.detectors.base import Detector, as_bgr, sort_people
from smplify.detectors.onnx_model import OnnxModel, OnnxPoseConfig, normalise
from smplify.errors import ModelFileError
from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["BottomUpOnnxDetector", "decode_yolo_pose", "letterbox"]


def letterbox(image: np.ndarray, input_size: tuple[int, int], value: int = 114):
    """Resize keeping the aspect ratio and pad to ``input_size`` ``(W, H)``.

    Returns:
        ``(padded (H, W, 3) uint8, scale r, (pad_x, pad_y))``; an image point ``p`` lands on
        ``p * r + pad`` in the padded image.
    """
    import cv2

    w_in, h_in = input_size
    h, w = image.shape[:2]
    r = min(w_in / w, h_in / h)
    nw, nh = int(round(w * r)), int(round(h * r))
    resized = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR) if (nw, nh) != (w, h) else image
    left, top = (w_in - nw) // 2, (h_in - nh) // 2
    out = cv2.copyMakeBorder(resized, top, h_in - nh - top, left, w_in - nw - left, cv2.BORDER_CONSTANT,
                             value=(value, value, value))
    return out, r, (float(left), float(top))


def decode_yolo_pose(pred: np.ndarray, num_keypoints: int, *, score_threshold: float = 0.25,
                     iou_threshold: float = 0.45) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode one image's YOLO-pose output.

    Args:
        pred: ``(C, A)`` or ``(A, C)`` with ``C = 5 + 3K`` (raw, NMS applied here) or
            ``C = 6 + 3K`` (NMS already applied: ``x0, y0, x1, y1, score, class, ...``).
        num_keypoints: K.
    Returns:
        ``boxes (M, 4)`` ``x0, y0, x1, y1``, ``scores (M,)`` and ``keypoints (M, K, 3)``
        ``x, y, conf``, in input pixels, highest score first.
    """
    import cv2

    k = num_keypoints
    raw, nms_done = 5 + 3 * k, 6 + 3 * k
    if pred.ndim != 2:
        raise ModelFileError(f"YOLO-pose output has shape {pred.shape}, expected (C, A) or (A, C)")
    c = raw if raw in pred.shape else (nms_done if nms_done in pred.shape else None)
    if c is None:
        raise ModelFileError(f"YOLO-pose output has shape {pred.shape}; for {k} keypoints one dimension "
                             f"must be {raw} (or {nms_done} with NMS built in)")
    if pred.shape[1] != c or (pred.shape[0] == c and pred.shape[1] > c):
        pred = pred.T
    pred = pred.astype(np.float32)
    if c == nms_done:
        boxes, scores, kp = pred[:, :4], pred[:, 4], pred[:, 6:]
        keep = np.flatnonzero(scores >= score_threshold)
    else:
        cxcywh, scores, kp = pred[:, :4], pred[:, 4], pred[:, 5:]
        boxes = np.concatenate([cxcywh[:, :2] - cxcywh[:, 2:] / 2, cxcywh[:, :2] + cxcywh[:, 2:] / 2], 1)
        cand = np.flatnonzero(scores >= score_threshold)
        if len(cand):
            xywh = [[float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])] for b in boxes[cand]]
            idx = cv2.dnn.NMSBoxes(xywh, [float(s) for s in scores[cand]], float(score_threshold),
                                   float(iou_threshold))
            keep = cand[np.asarray(idx, np.int64).reshape(-1)]
        else:
            keep = cand
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return boxes[keep], scores[keep], kp[keep].reshape(-1, k, 3)


class BottomUpOnnxDetector(Detector):
    """A YOLO-pose style ONNX model that finds people and keypoints in one pass.

    Args:
        model, config: from :class:`~smplify.detectors.onnx_model.OnnxModel` /
            :func:`~smplify.detectors.onnx_model.resolve_config`.
        min_conf: keypoint confidences below this become 0.
        score_threshold, iou_threshold: person score threshold and NMS overlap.
    """

    def __init__(self, model: OnnxModel, config: OnnxPoseConfig, *, min_conf: float = 0.0,
                 score_threshold: float = 0.25, iou_threshold: float = 0.45):
        self.model, self.config = model, config
        self.layout = config.layout
        self.name = f"onnx:{model.path.name}"
        self.min_conf = float(min_conf)
        self.score_threshold = float(score_threshold)
        self.iou_threshold = float(iou_threshold)

    def detect(self, image: np.ndarray, *, image_path: str | None = None) -> list[Keypoints2D]:
        image = as_bgr(image)
        padded, r, (px, py) = letterbox(image, self.config.input_size)
        x = normalise(padded[None], self.config, self.model.input_dtype)
        out = self.model.run(x)[0]
        pred = out[0] if out.ndim == 3 else out
        boxes, scores, kp = decode_yolo_pose(pred, len(get_layout(self.layout)),
                                             score_threshold=self.score_threshold,
                                             iou_threshold=self.iou_threshold)
        pad = np.array([px, py], np.float32)
        people = []
        for b, s, p in zip(boxes, scores, kp):
            xy = (p[:, :2] - pad) / r
            conf = p[:, 2]
            if self.min_conf > 0:
                conf = np.where(conf < self.min_conf, 0.0, conf)
            box = np.concatenate([(b[:2] - pad) / r, (b[2:] - pad) / r])
            people.append(Keypoints2D(self.layout, xy, conf, bbox=box, score=float(s)))
        return sort_people(people)
