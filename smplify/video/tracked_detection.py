"""`TrackedDetector`: a video's detector in tracking mode (mediapipe's, for several people).

In a video a person moves little from one frame to the next, so each person's body ROI comes
from the landmarks of the previous frame (the detector's ``next_rois``) and the person detector,
with its tiling the largest part of BlazePose's cost, runs only on a full-detection frame: the
first one, every ``every``-th one (people who walked in are found there), and any frame where a
tracked person's presence dropped (the lost track is searched for at once) or nobody is
tracked. On those frames the people still tracked keep their ROIs; the detector only adds
people. Photos never use this: each is detected whole.
"""

from __future__ import annotations

__all__ = ["TrackedDetector", "supports_tracking"]


def supports_tracking(detector) -> bool:
    """Whether ``detector.detect`` takes ``rois=`` and ``search=`` and gives ``next_rois`` (BlazePose does)."""
    return hasattr(detector, "next_rois") and hasattr(detector, "detect_people")


class TrackedDetector:
    """Wrap a tracking-capable detector; call :meth:`detect` once per frame, frames in order.

    Args:
        detector: e.g. :class:`~smplify.detectors.blazepose.BlazePoseDetector`.
        every: a full detection at least every ``every`` frames (1: every frame, no tracking).

    Attributes:
        full_detections: how many frames ran the person detector (for benchmarks and tests).
    """

    def __init__(self, detector, every: int = 10) -> None:
        if int(every) < 1:
            raise ValueError(f"TrackedDetector every must be >= 1, got {every}")
        self.detector, self.every = detector, int(every)
        self.name = getattr(detector, "name", type(detector).__name__)
        self.layout = getattr(detector, "layout", None)
        self.full_detections = 0
        self._rois: list = []
        self._since_full = 0

    def reset(self) -> None:
        """Forget the tracked people: the next frame runs the person detector. A video run resets
        at each window's first frame, so that a resumed run detects what an uninterrupted one did."""
        self._rois, self._since_full = [], 0

    def detect(self, image, image_path=None) -> list:
        """The frame's people (as the wrapped detector's ``detect``)."""
        det = self.detector
        if self._rois and self._since_full < self.every:
            people = det.detect(image, image_path=image_path, rois=self._rois)
            if len(people) >= len(self._rois):
                self._since_full += 1
                self._rois = list(det.next_rois)
                return people
        # the people still tracked keep their ROIs (a switch to the detector's ROI would move
        # their landmarks: more jitter); the detector adds the others
        people = det.detect(image, image_path=image_path, rois=self._rois or None, search=True)
        self.full_detections += 1
        self._since_full = 1
        self._rois = list(det.next_rois)
        return people

    def __getattr__(self, name):
        # everything else (masks, options, repr) is the wrapped detector's
        return getattr(self.__dict__["detector"], name)
