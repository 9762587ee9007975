"""Face keypoints: mediapipe's 468-point face mesh, on crops from the body's face points.

Per person (as mediapipe's holistic pipeline does, written from its graph options):

1. the face ROI from BlazePose's face points (nose, eyes, ears, mouth corners, points 0-10):
   turned so that the right eye -> left eye line is horizontal, the box of the points in that
   frame, squared on its long side and scaled by :data:`POSE_FACE_SCALE`;
2. ``face_landmark.onnx`` (192x192) on that crop: 468 points (x, y in crop pixels, z relative
   depth in the same units) and a face-presence logit;
3. once more on the ROI the points themselves give (eye corners 33 -> 263 horizontal, box of
   all points x 1.5, as mediapipe's face tracking does), kept when at least as sure;
4. where that finds no face (presence < 0.5) or the body's face points are unsure, the face
   detector (``face_detection_short_range.onnx``, 128x128) runs on a crop 3x the pose face box
   and the landmark model on the ROI its best detection gives (eyes horizontal, box x 1.5).

Points are returned in image pixels in the :data:`~smplify.keypoints.face468.FACE468` order;
``z`` is in image pixels too (scaled like x and y; larger = further from the camera).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from smplify.detectors.blazepose_anchors import SsdAnchorOptions, decode_detections, ssd_anchors, weighted_nms
from smplify.detectors.blazepose_roi import Roi, crop, crop_to_image
from smplify.detectors.bundled_models import load_bundled_model

__all__ = ["FaceResult", "FaceLandmarker", "FACE_MODEL_FILE", "FACE_DETECTOR_FILE", "POSE_FACE_SCALE",
           "roi_from_points", "face_roi_from_pose"]

FACE_MODEL_FILE = "face_landmark.onnx"
FACE_DETECTOR_FILE = "face_detection_short_range.onnx"
FACE_DETECTOR_ANCHORS = SsdAnchorOptions(input_size=128, num_layers=4, strides=(8, 16, 16, 16))
# ROI side over the long side of the box of BlazePose's face points (eyes, ears, mouth): on the
# shared COCO-WholeBody faces 1.5 and 2.0 find 3 of 4, 2.5 and 3.0 all 4 (bench_faces_hands.py)
POSE_FACE_SCALE = 2.5
_N, _DET_N = 192, 128


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80.0, 80.0)))


@dataclasses.dataclass(frozen=True)
class FaceResult:
    """One face: ``xy`` ``(468, 2)`` and ``z`` ``(468,)`` image pixels, ``presence`` in [0, 1],
    the ``roi`` the model ran on, and ``source`` (``"pose"`` or ``"face_detector"``)."""

    xy: np.ndarray
    z: np.ndarray
    presence: float
    roi: Roi
    source: str = "pose"


def roi_from_points(points: np.ndarray, start: np.ndarray, end: np.ndarray, scale: float) -> Roi:
    """A square ROI around ``points`` ``(M, 2)``, turned so that ``start -> end`` is horizontal.

    The box of the points in the turned frame, squared on its long side, times ``scale``.
    """
    d = np.asarray(end, float) - np.asarray(start, float)
    rot = -math.atan2(-d[1], d[0])  # mediapipe: target angle 0 minus the vector's angle (y up)
    rot = rot - 2 * math.pi * math.floor((rot + math.pi) / (2 * math.pi))
    c, s = math.cos(rot), math.sin(rot)
    r = np.array([[c, -s], [s, c]])
    pts = np.asarray(points, float)
    local = pts @ r  # image -> turned frame
    lo, hi = local.min(0), local.max(0)
    centre = r @ (0.5 * (lo + hi))
    return Roi(float(centre[0]), float(centre[1]), float(max(hi - lo) * scale), rot)


def face_roi_from_pose(xy: np.ndarray, conf: np.ndarray, min_conf: float = 0.5) -> Roi | None:
    """The face ROI from BlazePose-33 points ``(33, 2)`` px and ``(33,)`` confidences, or ``None``
    when fewer than both eyes and one more face point are sure enough (a face seen from behind)."""
    face = np.arange(11)
    ok = conf[face] >= min_conf
    if ok.sum() < 3 or conf[2] < min_conf or conf[5] < min_conf:
        return None
    return roi_from_points(xy[face][ok], xy[5], xy[2], POSE_FACE_SCALE)


class FaceLandmarker:
    """Runs ``face_landmark.onnx`` (and the face detector when needed); sessions shared per process."""

    def __init__(self, num_threads: int = 0) -> None:
        self._sess = load_bundled_model(FACE_MODEL_FILE, num_threads)
        self._in = self._sess.get_inputs()[0].name
        self._num_threads = num_threads
        self._det = None

    def run(self, rgb: np.ndarray, roi: Roi, source: str = "pose") -> FaceResult:
        """The face mesh inside ``roi`` (eyes horizontal in the crop)."""
        if not (roi.size > 2.0 and np.isfinite([roi.cx, roi.cy, roi.size, roi.rotation]).all()):
            return FaceResult(np.zeros((468, 2), np.float32), np.zeros(468, np.float32), 0.0, roi, source)
        x = crop(rgb, roi, _N).astype(np.float32)[None] * (1.0 / 255.0)
        lm, flag = self._sess.run(None, {self._in: x})
        raw = lm.reshape(468, 3)
        xy = crop_to_image(raw[:, :2], roi, _N).astype(np.float32)
        z = (raw[:, 2] * (roi.size / _N)).astype(np.float32)
        return FaceResult(xy, z, float(_sigmoid(flag.reshape(-1)[0])), roi, source)

    def refine(self, rgb: np.ndarray, first: FaceResult) -> FaceResult:
        """One more pass on the ROI ``first``'s own points give; the surer of the two."""
        second = self.run(rgb, roi_from_points(first.xy, first.xy[33], first.xy[263], 1.5), first.source)
        return second if second.presence >= first.presence else first

    def detect(self, rgb: np.ndarray, roi: Roi) -> Roi | None:
        """The face detector on the ``roi`` crop: the landmark ROI of its best face, or ``None``."""
        if self._det is None:
            self._det = load_bundled_model(FACE_DETECTOR_FILE, self._num_threads)
        x = crop(rgb, roi, _DET_N, border="zero").astype(np.float32) * (2.0 / 255.0) - 1.0
        boxes_raw, scores_raw = self._det.run(None, {self._det.get_inputs()[0].name: x[None]})
        boxes, kps, scores = decode_detections(boxes_raw[0], scores_raw[0], ssd_anchors(FACE_DETECTOR_ANCHORS),
                                               min_score=0.5, num_keypoints=6, scale=float(_DET_N))
        boxes, kps, scores = weighted_nms(boxes, kps, scores, iou_threshold=0.3)
        if not len(scores):
            return None
        eyes = crop_to_image(kps[0, :2] * _DET_N, roi, _DET_N)  # 0: right eye, 1: left eye
        corners = crop_to_image(np.array([[boxes[0][0], boxes[0][1]], [boxes[0][2], boxes[0][1]],
                                          [boxes[0][2], boxes[0][3]], [boxes[0][0], boxes[0][3]]]) * _DET_N,
                                roi, _DET_N)
        return roi_from_points(corners, eyes[0], eyes[1], 1.5)

    def from_pose(self, rgb: np.ndarray, xy: np.ndarray, conf: np.ndarray) -> FaceResult | None:
        """The face of one BlazePose person (``xy`` ``(33, 2)`` px, ``conf`` ``(33,)``), or ``None``."""
        roi = face_roi_from_pose(xy, conf)
        best = None
        if roi is not None:
            best = self.run(rgb, roi)
            if best.presence >= 0.5:
                return self.refine(rgb, best)
        loose = face_roi_from_pose(xy, conf, min_conf=0.0)
        search = Roi(loose.cx, loose.cy, loose.size * 1.5, loose.rotation) if loose is not None else None
        droi = self.detect(rgb, search) if search is not None else None
        if droi is not None:
            found = self.run(rgb, droi, "face_detector")
            if found.presence >= 0.5:
                return self.refine(rgb, found)
        return best
