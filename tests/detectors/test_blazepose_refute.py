"""False people dropped by the second landmark pass (smplify.detectors.blazepose_tta.second_pass_refutes)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from smplify.detectors.blazepose import BlazePoseDetector, LandmarkPass
from smplify.detectors.blazepose_roi import Roi
from smplify.detectors.blazepose_tta import AGREE_FRAC, SECOND_PRESENCE, second_pass_refutes

ROOT = Path(__file__).resolve().parents[2]
SKIER = ROOT / "samples" / "skier.jpg"
S5 = (ROOT / ".." / "shared" / "data" / "h36m" / "S5" / "S5_SittingDown.54138969"
      / "S5_SittingDown.54138969_002061.jpg")


def _pass(xy, presence: float) -> LandmarkPass:
    return LandmarkPass(np.asarray(xy, np.float32), np.full(39, 0.9, np.float32), presence,
                        np.zeros((39, 3), np.float32), Roi(0.0, 0.0, 100.0), {})


def _body() -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.uniform([100, 100], [200, 400], size=(39, 2))  # box diagonal ~316 px


def test_a_second_pass_elsewhere_and_unsure_refutes():
    first = _body()
    far = first + 0.2 * 316  # every point moved by ~0.28 x the diagonal
    assert second_pass_refutes(_pass(first, 0.99), _pass(far, 0.5))
    # the same reading far off but sure of a person (a neighbour) does not refute
    assert not second_pass_refutes(_pass(first, 0.99), _pass(far, 0.999))
    # nor does an unsure pass that reads the same body
    near = first + 0.5 * AGREE_FRAC * 316 / np.sqrt(2)
    assert not second_pass_refutes(_pass(first, 0.99), _pass(near, 0.5))
    assert SECOND_PRESENCE < 1.0


@pytest.fixture(scope="module")
def detector():
    return BlazePoseDetector(num_threads=1)


def _doubting(det: BlazePoseDetector, monkeypatch) -> None:
    """Make every pass after a person's first read elsewhere (0.3 x its box diagonal off) and doubt."""
    real_person, real_landmarks, state = det._person, det.landmarks, {"n": 0}

    def person(rgb, kp):
        state["n"] = 0
        return real_person(rgb, kp)

    def landmarks(rgb, roi, *, mirrored=False):
        lp = real_landmarks(rgb, roi, mirrored=mirrored)
        state["n"] += 1
        if state["n"] == 1:
            return lp
        return lp._replace(xy=lp.xy + 0.3 * float(np.hypot(*np.ptp(lp.xy[:33], 0))), presence=0.3)

    monkeypatch.setattr(det, "_person", person)
    monkeypatch.setattr(det, "landmarks", landmarks)


def test_detector_drops_a_person_its_second_pass_refutes(monkeypatch):
    """The skier with its second pass made to read elsewhere and doubt: dropped; refute=False keeps it."""
    img = cv2.imread(str(SKIER))
    on, off = BlazePoseDetector(num_threads=1), BlazePoseDetector(num_threads=1, refute=False)
    assert len(on.detect(img)) == 1
    _doubting(on, monkeypatch)
    _doubting(off, monkeypatch)
    assert on.detect(img) == []
    assert len(off.detect(img)) == 1


def test_real_people_are_kept(detector):
    """The skier stays one person; the skier beside its mirror image, two."""
    img = cv2.imread(str(SKIER))
    people = detector.detect(img)
    assert len(people) == 1
    pair = np.concatenate([img, img[:, ::-1]], axis=1)
    people = detector.detect(pair)
    assert len(people) == 2
    xs = sorted(float(np.median(p.xy[:, 0])) for p in people)
    assert xs[0] < img.shape[1] < xs[1]


@pytest.mark.skipif(not S5.is_file(), reason="needs ../shared (Human3.6M S5 frame)")
def test_h36m_s5_false_person_on_the_raised_leg_is_dropped(detector):
    """S5 (sitting, a leg raised) shows one person; without the check a second one lies along the leg."""
    img = cv2.imread(str(S5))
    assert len(BlazePoseDetector(num_threads=1, refute=False).detect(img)) == 2
    people = detector.detect(img)
    assert len(people) == 1
    x0, y0, x1, y1 = people[0].bbox
    assert 330 < x0 < 400 and 650 < y1 < 740  # the real one, ~[364, 537]-[583, 698]
