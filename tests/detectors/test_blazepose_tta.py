"""Test-time augmentation of the BlazePose landmark model (smplify.detectors.blazepose_tta)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from smplify.detectors.blazepose_roi import roi_from_alignment
from smplify.detectors.blazepose_tta import (EXTRA_WEIGHT, FLIP_PERM, agreeing, combine_passes,
                                             extra_pass_weights, mirror_back, spread_confidence)
from smplify.errors import ConfigError
from smplify.keypoints.layouts import BLAZEPOSE33

SKIER = Path(__file__).resolve().parents[2] / "samples" / "skier.jpg"
I = {n: i for i, n in enumerate(BLAZEPOSE33)}


def test_flip_perm_swaps_sides_and_keeps_the_middle():
    assert sorted(FLIP_PERM) == list(range(39))
    assert (FLIP_PERM[FLIP_PERM] == np.arange(39)).all()  # an involution
    for n, i in I.items():
        if n.startswith("left_"):
            assert FLIP_PERM[i] == I["right_" + n[5:]], n
        elif n.startswith("right_"):
            assert FLIP_PERM[i] == I["left_" + n[6:]], n
    assert FLIP_PERM[I["mouth_left"]] == I["mouth_right"]
    assert FLIP_PERM[I["nose"]] == I["nose"]
    assert (FLIP_PERM[33:] == np.arange(33, 39)).all()


def test_mirror_back_mirrors_x_and_swaps_names():
    rng = np.random.default_rng(0)
    uv, conf, world = rng.random((39, 2)), rng.random(39), rng.normal(size=(39, 3)).astype(np.float32)
    uv2, conf2, world2 = mirror_back(uv, conf, world)
    i, j = I["left_wrist"], I["right_wrist"]
    assert uv2[i, 0] == pytest.approx(1.0 - uv[j, 0]) and uv2[i, 1] == pytest.approx(uv[j, 1])
    assert conf2[i] == conf[j]
    assert world2[i, 0] == pytest.approx(-world[j, 0]) and world2[i, 2] == pytest.approx(world[j, 2])
    k = I["nose"]
    assert uv2[k, 0] == pytest.approx(1.0 - uv[k, 0])


def test_spread_lowers_the_confidence_of_points_the_passes_disagree_on():
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 200, (39, 2))
    b = a.copy()
    b[5] += 60.0  # one point 60 px apart on a ~280 px body
    conf = np.full((2, 39), 0.9)
    mean, spread, c = spread_confidence(np.stack([a, b]), conf)
    assert spread[5] == pytest.approx(np.hypot(30, 30), rel=1e-3)
    assert c[5] < 0.7 * c[0] and c[0] == pytest.approx(0.9)
    # the mean follows the surer pass
    conf[1, 7] = 0.1
    b[7] += 20.0
    mean, _, _ = spread_confidence(np.stack([a, b]), conf)
    assert np.linalg.norm(mean[7] - a[7]) < 0.15 * 20.0 * np.sqrt(2)


def _pass(xy, conf=0.9):
    from smplify.detectors.blazepose import LandmarkPass
    from smplify.detectors.blazepose_roi import Roi

    xy = np.asarray(xy, np.float32)
    return LandmarkPass(xy, np.full(39, conf, np.float32), 0.99, np.zeros((39, 3), np.float32),
                        Roi(0.0, 0.0, 100.0), {"f": 1})


def test_agreeing_drops_a_pass_on_another_body_and_combine_keeps_the_first_roi():
    rng = np.random.default_rng(2)
    a = rng.uniform(0, 200, (39, 2))
    near, far = _pass(a + 2.0), _pass(a + 150.0)
    kept = agreeing([_pass(a), near, far])
    assert len(kept) == 2 and kept[1] is near
    out = combine_passes(kept)
    # where the passes agree the first (tighter) one leads the mean
    shift = np.linalg.norm(out.xy - a, axis=1)
    assert (shift > 0.2 * np.hypot(2, 2)).all() and (shift < 0.35 * np.hypot(2, 2)).all()
    assert out.roi == kept[0].roi and out.features == {"f": 1} and out.presence == 0.99


@pytest.fixture(scope="module")
def skier_pass():
    from smplify.detectors.blazepose import BlazePoseDetector

    det = BlazePoseDetector(num_threads=1, max_people=1)
    img = cv2.imread(str(SKIER))
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    kp = det.detect_people(rgb)[0][0]
    roi = roi_from_alignment(kp[0], kp[1], expand=1.25)
    return det, rgb, img, roi


def test_mirrored_pass_reads_the_same_person_with_the_same_names(skier_pass):
    det, rgb, _, roi = skier_pass
    plain, mirrored = det.landmarks(rgb, roi), det.landmarks(rgb, roi, mirrored=True)
    diag = float(np.hypot(*np.ptp(plain.xy[:33], axis=0)))
    body = [I[n] for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip", "left_knee",
                           "right_knee", "left_elbow", "right_elbow")]
    d = np.linalg.norm(mirrored.xy[body] - plain.xy[body], axis=1)
    assert d.max() < 0.05 * diag, d
    # the skier faces the camera: her left shoulder stays on the image's right
    assert mirrored.xy[I["left_shoulder"], 0] > mirrored.xy[I["right_shoulder"], 0]
    # the world landmarks: her left side too (camera axes, x right)
    assert mirrored.world[I["left_hip"], 0] > mirrored.world[I["right_hip"], 0]
    assert mirrored.features == {}


def test_tta_settings(skier_pass):
    from smplify.detectors.blazepose import BlazePoseDetector

    _, _, img, _ = skier_pass
    with pytest.raises(ConfigError, match="tta"):
        BlazePoseDetector(tta="sideways")
    one = BlazePoseDetector(num_threads=1, tta="none").detect(img)[0]
    for tta in ("second", "flip", "flip+second"):
        p = BlazePoseDetector(num_threads=1, tta=tta).detect(img)[0]
        diag = float(np.hypot(*np.ptp(one.xy, axis=0)))
        d = np.linalg.norm(p.xy - one.xy, axis=1)
        assert np.median(d) < 0.03 * diag and 0 < d.max(), tta
        assert p.score == pytest.approx(one.score)


def test_detector_tta_flag_reaches_the_detector_and_is_refused_elsewhere():
    import argparse

    from smplify.cli.detect_command import add_detector_arguments, detector_options

    ap = argparse.ArgumentParser()
    add_detector_arguments(ap)
    assert detector_options(ap.parse_args(["--detector-tta", "flip+second"])) == {"tta": "flip+second"}
    assert "tta" not in detector_options(ap.parse_args([]))
    with pytest.raises(ConfigError, match="--detector-tta"):
        detector_options(ap.parse_args(["--detector", "coco:a.json", "--detector-tta", "none"]))


def test_extra_pass_weights_rise_where_the_passes_part():
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 200, (39, 2))
    b = a.copy()
    b[4] += 40.0  # ~0.2 of the box diagonal
    w = extra_pass_weights(np.stack([a, b]))
    assert (w[0] == 1.0).all()
    assert w[1, 0] == pytest.approx(EXTRA_WEIGHT) and w[1, 4] > 0.95
