"""Tracking mode of a video's detector: the person detector runs only where it is needed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from smplify.video.tracked_detection import TrackedDetector, supports_tracking

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "pose2sim_single_person.mp4"


class FakeDetector:
    """Records its calls; ``n_people`` people on a full detection, ``tracked(rois)`` with ROIs."""

    name = "fake"

    def __init__(self, n_people=2, tracked=None):
        self.n_people, self.tracked = n_people, tracked or (lambda rois: len(rois))
        self.calls: list[str] = []
        self.next_rois: list = []
        self.search_rois: list = []

    def detect_people(self, rgb):  # pragma: no cover - presence marks the tracking protocol
        raise AssertionError

    def detect(self, image, image_path=None, rois=None, search=False):
        if rois is None or search:
            self.calls.append("full")
            self.search_rois.append(rois)
            n = self.n_people
        else:
            self.calls.append("rois")
            n = self.tracked(rois)
        self.next_rois = [("roi", k) for k in range(n)]
        return [f"person{k}" for k in range(n)]


def _run(det, n_frames, every):
    t = TrackedDetector(det, every=every)
    out = []
    for _ in range(n_frames):
        out.append(t.detect(np.zeros((4, 4, 3), np.uint8)))
    return t, out


def test_detector_runs_every_k_frames_only():
    det = FakeDetector()
    t, out = _run(det, 12, every=5)
    assert det.calls == ["full", "rois", "rois", "rois", "rois", "full", "rois", "rois", "rois", "rois",
                         "full", "rois"]
    assert t.full_detections == 3
    # the people tracked keep their ROIs on a full-detection frame (the detector only adds people)
    assert det.search_rois == [None, [("roi", 0), ("roi", 1)], [("roi", 0), ("roi", 1)]]
    assert all(len(o) == 2 for o in out)


def test_lost_track_triggers_a_full_detection_on_that_frame():
    det = FakeDetector(tracked=lambda rois: len(rois) - 1 if len(det.calls) == 3 else len(rois))
    t, out = _run(det, 6, every=10)
    # the third frame lost a person with the ROIs: the detector runs again on that frame
    assert det.calls == ["full", "rois", "rois", "full", "rois", "rois", "rois"]
    assert [len(o) for o in out] == [2] * 6


def test_nobody_tracked_detects_every_frame():
    det = FakeDetector(n_people=0)
    t, _ = _run(det, 4, every=10)
    assert det.calls == ["full"] * 4
    assert t.full_detections == 4


def test_every_one_is_rejected_below_one_and_plain_detectors_are_not_wrapped():
    with pytest.raises(ValueError):
        TrackedDetector(FakeDetector(), every=0)

    class Plain:
        def detect(self, image, image_path=None):
            return []

    assert supports_tracking(FakeDetector()) and not supports_tracking(Plain())


@pytest.mark.skipif(not SAMPLE.is_file(), reason="samples/pose2sim_single_person.mp4 missing")
def test_blazepose_tracking_follows_the_people_without_the_person_detector():
    import cv2

    from smplify.detectors.blazepose import BlazePoseDetector

    cap = cv2.VideoCapture(str(SAMPLE))
    frames = [cap.read()[1] for _ in range(4)]
    plain = BlazePoseDetector(num_threads=1)
    det = BlazePoseDetector(num_threads=1)
    calls = []
    people_of = det.detect_people
    det.detect_people = lambda rgb: (calls.append(1), people_of(rgb))[1]
    t = TrackedDetector(det, every=10)
    for img in frames:
        tracked = t.detect(img)
        whole = plain.detect(img)
        # each tracked person is one the whole-image detection finds, at about the same place
        for p in tracked:
            d = [np.median(np.linalg.norm(p.xy[:33] - q.xy[:33], axis=1)) for q in whole]
            assert min(d) < 0.02 * img.shape[0]
        assert len(tracked) >= 2
    assert len(calls) == t.full_detections == 1


def test_fit_video_wraps_tracking_detectors_only_and_refuses_detect_every_below_one():
    from smplify.errors import ConfigError
    from smplify.video.run import _detector

    det, _ = _detector(FakeDetector(), None, 10)
    assert isinstance(det, TrackedDetector) and det.every == 10
    det, _ = _detector(FakeDetector(), None, 1)
    assert isinstance(det, FakeDetector)
    with pytest.raises(ConfigError, match="detect-every"):
        _detector(FakeDetector(), None, 0)


def test_each_window_starts_from_a_full_detection_so_a_resumed_run_detects_alike():
    """The prefetcher resets the tracking at the window starts it is given: frames 0-7 in
    windows of 4 detect the same whether the run starts at frame 0 or resumes at frame 4."""
    from smplify.video.inputs import Frame, Prefetcher

    def calls(start):
        det = FakeDetector()
        t = TrackedDetector(det, every=10)
        frames = (Frame(i, np.zeros((4, 4, 3), np.uint8)) for i in range(start, 8))
        with Prefetcher(frames, t, depth=2, reset_at=frozenset({0, 4})) as p:
            for _ in p:
                pass
        return det.calls

    whole, resumed = calls(0), calls(4)
    assert whole == ["full", "rois", "rois", "rois", "full", "rois", "rois", "rois"]
    assert whole[4:] == resumed
