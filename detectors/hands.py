"""Hand keypoints from mediapipe's hand landmark model, on crops around a body model's wrists.

No palm detector: each hand's crop comes from the body landmarks (wrist, index and pinky
knuckles), as mediapipe's holistic pipeline derives it. The model returns 21 points per hand in
the OpenPose / COCO-WholeBody hand order (wrist, then thumb, index, middle, ring, pinky from
base to tip), which is the order of :func:`smplify.keypoints.layouts.hand21`.

The model handles left and right hands alike (mediapipe runs it on both without mirroring);
which hand a crop holds is known from the body's wrist it was taken around. The model's own
handedness output is returned for checking only: mediapipe names it for a mirrored (selfie)
image, so on an ordinary photo its "Right" (score > 0.5) means the person's left hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.detectors.blazepose_roi import Roi, crop, crop_to_image, hand_roi
from smplify.detectors.bundled_models import load_bundled_model

__all__ = ["HandResult", "HandLandmarker", "HAND_MODEL_FILE"]

HAND_MODEL_FILE = "hand_landmark_full.onnx"
_N = 224


@dataclasses.dataclass(frozen=True)
class HandResult:
    """One hand: ``xy`` ``(21, 2)`` image pixels, ``presence`` in [0, 1] (the model's hand flag),
    ``mirrored_right`` in [0, 1] (the model's handedness score, selfie convention), ``roi``."""

    xy: np.ndarray
    presence: float
    mirrored_right: float
    roi: Roi


class HandLandmarker:
    """Runs ``hand_landmark_full.onnx`` on hand crops; the session is shared per process."""

    def __init__(self, num_threads: int = 0) -> None:
        self._sess = load_bundled_model(HAND_MODEL_FILE, num_threads)
        self._in = self._sess.get_inputs()[0].name

    def from_body_points(self, rgb: np.ndarray, wrist: np.ndarray, index: np.ndarray,
                         pinky: np.ndarray) -> HandResult:
        """Hand keypoints in the crop that the wrist / index / pinky knuckle points give.

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB image.
            wrist, index, pinky: ``(2,)`` image pixel positions from the body model.
        """
        roi = hand_roi(wrist, index, pinky)
        return self.run(rgb, roi)

    def run(self, rgb: np.ndarray, roi: Roi) -> HandResult:
        """Hand keypoints inside ``roi`` (fingers pointing up in the crop)."""
        if not (roi.size > 1.0 and np.isfinite([roi.cx, roi.cy, roi.size, roi.rotation]).all()):
            return HandResult(np.zeros((21, 2), np.float32), 0.0, 0.0, roi)
        x = crop(rgb, roi, _N).astype(np.float32)[None] * (1.0 / 255.0)
        lm, flag, handed, _ = self._sess.run(None, {self._in: x})
        uv = lm.reshape(21, 3)[:, :2]
        xy = crop_to_image(uv, roi, _N).astype(np.float32)
        return HandResult(xy, float(flag.reshape(-1)[0]), float(handed.reshape(-1)[0]), roi)
