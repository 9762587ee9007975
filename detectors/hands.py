"""Hand keypoints from mediapipe's hand landmark model, on crops around a body model's wrists.

No palm detector: each hand's crop comes from the body landmarks (wrist, index and pinky
knuckles), as mediapipe's holistic pipeline derives it; when the model finds a hand there, it
runs once more on the crop its own landmarks give (as mediapipe's hand tracking does). The model returns 21 points per hand in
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
from smplify.detectors.bundled_models import load_bundled_model

__all__ = ["HandResult", "HandLandmarker", "HAND_MODEL_FILE", "roi_from_hand_landmarks"]

HAND_MODEL_FILE = "hand_landmark_full.onnx"
_N = 224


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


class HandLandmarker:
    """Runs ``hand_landmark_full.onnx`` on hand crops; the session is shared per process."""

    def __init__(self, num_threads: int = 0) -> None:
        self._sess = load_bundled_model(HAND_MODEL_FILE, num_threads)
        self._in = self._sess.get_inputs()[0].name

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
        first = self.run(rgb, roi)
        if first.presence < 0.5:
            return first
        # second pass on the ROI the hand's own landmarks give (mediapipe's hand tracking ROI)
        second = self.run(rgb, roi_from_hand_landmarks(first.xy))
        return second if second.presence >= first.presence * 0.9 else first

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
