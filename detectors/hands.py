"""Hand keypoints from mediapipe's hand landmark model, on crops around a body model's wrists.

Each hand's crop first comes from the body landmarks (wrist, index and pinky knuckles), as
mediapipe's holistic pipeline derives it; where no hand is found there, crops along the forearm
and then the palm detector's palms near the wrist are tried (:meth:`HandLandmarker.find`). When
the model finds a hand, it runs once more on the crop its own landmarks give (as mediapipe's
hand tracking does). The model returns 21 points per hand in
the OpenPose / COCO-WholeBody hand order (wrist, then thumb, index, middle, ring, pinky from
base to tip), which is the order of :func:`smplify.keypoints.layouts.hand21`.

The model handles left and right hands alike (mediapipe runs it on both without mirroring);
which hand a crop holds is known from the body's wrist it was taken around. The model's own
handedness output is returned for checking only: mediapipe names it for a mirrored (selfie)
image, so on an ordinary photo its "Right" (score > 0.5) means the person's left hand.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from smplify.detectors.blazepose_roi import (Roi, crop, crop_to_image, hand_roi, roi_from_alignment,
                                             world_to_camera_axes)
from smplify.detectors.blazepose_anchors import SsdAnchorOptions, decode_detections, ssd_anchors, weighted_nms
from smplify.detectors.bundled_models import load_bundled_model

__all__ = ["HandResult", "HandLandmarker", "HAND_MODEL_FILE", "PALM_MODEL_FILE", "roi_from_hand_landmarks",
           "forearm_rois"]

HAND_MODEL_FILE = "hand_landmark_full.onnx"
PALM_MODEL_FILE = "palm_detection_full.onnx"
PALM_ANCHORS = SsdAnchorOptions(input_size=192, num_layers=4, strides=(8, 16, 16, 16))
_N, _PALM_N = 224, 192


@dataclasses.dataclass(frozen=True)
class HandResult:
    """One hand: ``xy`` ``(21, 2)`` image pixels, ``presence`` in [0, 1] (the model's hand flag),
    ``mirrored_right`` in [0, 1] (the model's handedness score, selfie convention), ``roi``, and
    ``world`` ``(21, 3)``: the model's world landmarks in metres (origin near the hand's centre),
    turned to the camera's axes (x right, y down, z away from the camera)."""

    xy: np.ndarray
    presence: float
    mirrored_right: float
    roi: Roi
    world: np.ndarray


def roi_from_hand_landmarks(xy: np.ndarray, *, expand: float = 2.0, shift_y: float = -0.1) -> Roi:
    """The hand ROI from 21 hand points ``(21, 2)`` image px (mediapipe's hand landmarks -> ROI).

    Rotation from the wrist (0) to the middle-finger base (9) pointing up; the box of the wrist
    and the finger bases (0, 1, 2, 5, 9, 13, 17) in that rotated frame, shifted by ``shift_y``
    of its height towards the fingers, squared on its long side and expanded ``expand`` times.
    """
    xy = np.asarray(xy, float)
    wrist, middle = xy[0], xy[9]
    rot = roi_from_alignment(wrist, middle, expand=1.0).rotation
    c, s = math.cos(rot), math.sin(rot)
    r = np.array([[c, -s], [s, c]])  # crop frame -> image
    pts = xy[[0, 1, 2, 5, 9, 13, 17]]
    centre0 = 0.5 * (pts.min(0) + pts.max(0))
    local = (pts - centre0) @ r  # image -> crop frame (r is orthonormal)
    lo, hi = local.min(0), local.max(0)
    w, h = hi - lo
    centre = centre0 + r @ (0.5 * (lo + hi)) + r @ np.array([0.0, shift_y * h])
    return Roi(float(centre[0]), float(centre[1]), float(max(w, h) * expand), rot)


def forearm_rois(wrist: np.ndarray, elbow: np.ndarray) -> list[Roi]:
    """Hand ROIs along the forearm: elbow -> wrist pointing up in the crop, centred 0.4 forearm
    lengths beyond the wrist (a hand is about 0.75 forearm long), 1.5 and 2.2 forearms wide."""
    w, e = np.asarray(wrist, float), np.asarray(elbow, float)
    d = w - e
    if not np.isfinite(d).all() or float(np.linalg.norm(d)) < 2.0:
        return []
    rot = roi_from_alignment(e, w).rotation
    c = w + 0.4 * d
    length = float(np.linalg.norm(d))
    return [Roi(float(c[0]), float(c[1]), k * length, rot) for k in (1.5, 2.2)]


def _palm_to_hand_roi(corners: np.ndarray, wrist: np.ndarray, middle: np.ndarray) -> Roi:
    """mediapipe's palm detection -> hand ROI (rotation wrist -> middle base up; shift -0.5; x2.6)."""
    rot = roi_from_alignment(wrist, middle).rotation
    c, s = math.cos(rot), math.sin(rot)
    r = np.array([[c, -s], [s, c]])
    local = np.asarray(corners, float) @ r
    lo, hi = local.min(0), local.max(0)
    w, h = hi - lo
    centre = r @ (0.5 * (lo + hi)) + r @ np.array([0.0, -0.5 * h])
    return Roi(float(centre[0]), float(centre[1]), float(max(w, h) * 2.6), rot)


class HandLandmarker:
    """Runs ``hand_landmark_full.onnx`` on hand crops; the session is shared per process."""

    def __init__(self, num_threads: int = 0) -> None:
        self._sess = load_bundled_model(HAND_MODEL_FILE, num_threads)
        self._in = self._sess.get_inputs()[0].name
        self._num_threads = num_threads
        self._palm = None

    def find(self, rgb: np.ndarray, wrist: np.ndarray, elbow: np.ndarray, index: np.ndarray,
             pinky: np.ndarray, search: str = "palm") -> HandResult:
        """One body side's hand: the first of these crops where the model finds a hand whose
        wrist lies within half a forearm of the body's wrist.

        1. the crop from the body's wrist and knuckle points (:meth:`from_body_points`);
        2. (``search="all"``) crops along the forearm (:func:`forearm_rois`): the elbow -> wrist
           direction up, centred beyond the wrist, of 1.5 and 2.2 forearm lengths; the knuckle
           points of a small or blurred hand are often wrong where the forearm is not;
        3. (``search="palm"`` or ``"all"``) the palm detector (``palm_detection_full.onnx``) on a crop of 3
           forearm lengths around the wrist, the palm nearest the body's wrist
           (:meth:`palm_rois`).

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            wrist, elbow, index, pinky: ``(2,)`` image pixels from the body model.
            search: ``"wrist"`` (step 1 only), ``"palm"`` (steps 1 and 3) or ``"all"``.
        Returns:
            the hand found, or the first crop's result (with its low presence) when none is.
        """
        forearm = float(np.linalg.norm(np.asarray(wrist, float) - np.asarray(elbow, float)))
        first = self.from_body_points(rgb, wrist, index, pinky, min_size=1.2 * forearm)
        if search == "wrist" or self._near(first, wrist, forearm):
            return first
        for roi in forearm_rois(wrist, elbow) if search == "all" else []:
            hand = self._track(rgb, roi)
            if self._near(hand, wrist, forearm):
                return hand
        for roi in self.palm_rois(rgb, wrist, elbow):
            hand = self._track(rgb, roi)
            if self._near(hand, wrist, forearm):
                return hand
        return first

    @staticmethod
    def _near(hand: HandResult, wrist: np.ndarray, forearm: float) -> bool:
        return hand.presence >= 0.5 and float(np.linalg.norm(hand.xy[0] - wrist)) <= 0.5 * max(forearm, 4.0)

    def palm_rois(self, rgb: np.ndarray, wrist: np.ndarray, elbow: np.ndarray) -> list[Roi]:
        """The hand ROI of the palm nearest the wrist, from the palm detector on a crop around it.

        As mediapipe's palm -> hand ROI: turned so that the palm's wrist -> middle-finger base
        keypoints point up, the palm box shifted half its height towards the fingers, squared
        and expanded 2.6 times.
        """
        if self._palm is None:
            self._palm = load_bundled_model(PALM_MODEL_FILE, self._num_threads)
        w, e = np.asarray(wrist, float), np.asarray(elbow, float)
        forearm = max(float(np.linalg.norm(w - e)), 4.0)
        search = Roi(float(w[0]), float(w[1]), 3.0 * forearm, roi_from_alignment(e, w).rotation)
        x = crop(rgb, search, _PALM_N, border="zero").astype(np.float32)[None] * (1.0 / 255.0)
        raw_boxes, raw_scores = self._palm.run(None, {self._palm.get_inputs()[0].name: x})
        boxes, kps, scores = decode_detections(raw_boxes[0], raw_scores[0], ssd_anchors(PALM_ANCHORS),
                                               min_score=0.5, num_keypoints=7, scale=float(_PALM_N))
        boxes, kps, scores = weighted_nms(boxes, kps, scores, iou_threshold=0.3)
        rois = []
        for box, kp in zip(boxes, kps):
            k = crop_to_image(kp * _PALM_N, search, _PALM_N)
            corners = crop_to_image(np.array([[box[0], box[1]], [box[2], box[1]], [box[2], box[3]],
                                              [box[0], box[3]]]) * _PALM_N, search, _PALM_N)
            rois.append(_palm_to_hand_roi(corners, k[0], k[2]))
        rois.sort(key=lambda r: float(np.hypot(r.cx - w[0], r.cy - w[1])))
        return rois[:1]

    def _track(self, rgb: np.ndarray, roi: Roi) -> HandResult:
        first = self.run(rgb, roi)
        if first.presence < 0.5:
            return first
        second = self.run(rgb, roi_from_hand_landmarks(first.xy))
        return second if second.presence >= first.presence * 0.9 else first

    def from_body_points(self, rgb: np.ndarray, wrist: np.ndarray, index: np.ndarray,
                         pinky: np.ndarray, min_size: float = 0.0) -> HandResult:
        """Hand keypoints in the crop that the wrist / index / pinky knuckle points give.

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            wrist, index, pinky: ``(2,)`` image pixel positions from the body model.
            min_size: smallest ROI side in pixels (a fist's knuckles can sit on the wrist).
        """
        roi = hand_roi(wrist, index, pinky)
        if roi.size < min_size:
            roi = Roi(roi.cx, roi.cy, float(min_size), roi.rotation)
        # then a second pass on the ROI the hand's own landmarks give (mediapipe's hand tracking)
        return self._track(rgb, roi)

    def run(self, rgb: np.ndarray, roi: Roi) -> HandResult:
        """Hand keypoints inside ``roi`` (fingers pointing up in the crop)."""
        if not (roi.size > 1.0 and np.isfinite([roi.cx, roi.cy, roi.size, roi.rotation]).all()):
            return HandResult(np.zeros((21, 2), np.float32), 0.0, 0.0, roi, np.zeros((21, 3), np.float32))
        x = crop(rgb, roi, _N).astype(np.float32)[None] * (1.0 / 255.0)
        lm, flag, handed, world = self._sess.run(None, {self._in: x})
        uv = lm.reshape(21, 3)[:, :2]
        xy = crop_to_image(uv, roi, _N).astype(np.float32)
        world = world_to_camera_axes(world.reshape(21, 3), roi.rotation)
        return HandResult(xy, float(flag.reshape(-1)[0]), float(handed.reshape(-1)[0]), roi, world)
