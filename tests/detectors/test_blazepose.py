"""BlazePose on onnxruntime: anchors, decoding, NMS, ROI geometry, and the bundled models on samples."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from smplify.detectors import blazepose_anchors as A
from smplify.detectors.blazepose_roi import Roi, crop, crop_to_image, hand_roi, image_to_crop, roi_from_alignment
from smplify.errors import ConfigError, InputFileError, ModelFileError
from smplify.keypoints import get_layout

ROOT = Path(__file__).resolve().parents[2]
SKIER = ROOT / "samples" / "skier.jpg"
SHARED = ROOT / ".." / "shared"


# -- anchors, decoding, NMS -------------------------------------------------------------------

def test_anchors_match_the_model_layout():
    a = A.ssd_anchors()
    assert a.shape == (2254, 4)
    # stride 8: 28x28 cells x 2 anchors, then stride 16: 14x14 x 2, then stride 32: 7x7 x 6
    np.testing.assert_allclose(a[0], [0.5 / 28, 0.5 / 28, 1, 1])
    np.testing.assert_allclose(a[1], a[0])
    np.testing.assert_allclose(a[2, :2], [1.5 / 28, 0.5 / 28])
    np.testing.assert_allclose(a[1568, :2], [0.5 / 14, 0.5 / 14])
    np.testing.assert_allclose(a[1568 + 392:1568 + 392 + 6, :2], [[0.5 / 7, 0.5 / 7]] * 6)
    np.testing.assert_allclose(a[-1, :2], [6.5 / 7, 6.5 / 7])


def test_decode_detections_inverts_the_encoding():
    anchors = A.ssd_anchors()
    raw = np.zeros((2254, 12), np.float32)
    logits = np.full((2254, 1), -10.0, np.float32)
    i = 700
    ax, ay = anchors[i, :2]
    box = np.array([0.30, 0.20, 0.50, 0.60])  # x0 y0 x1 y1, normalised
    cx, cy, w, h = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2, box[2] - box[0], box[3] - box[1]
    raw[i, :4] = [(cx - ax) * 224, (cy - ay) * 224, w * 224, h * 224]
    kps = np.array([[0.4, 0.5], [0.4, 0.3], [0.41, 0.35], [0.42, 0.25]])
    raw[i, 4:] = ((kps - [ax, ay]) * 224).reshape(-1)
    logits[i] = 3.0
    b, k, s = A.decode_detections(raw, logits, anchors, min_score=0.5)
    assert b.shape == (1, 4) and k.shape == (1, 4, 2)
    np.testing.assert_allclose(b[0], box, atol=1e-6)
    np.testing.assert_allclose(k[0], kps, atol=1e-6)
    assert s[0] == pytest.approx(1 / (1 + math.exp(-3)))


def test_weighted_nms_merges_overlaps_and_keeps_separate_boxes():
    boxes = np.array([[0, 0, 1, 1], [0.1, 0, 1.1, 1], [3, 3, 4, 4]], np.float32)
    kps = np.array([[[0, 0]], [[1, 1]], [[5, 5]]], np.float32)
    scores = np.array([0.9, 0.3, 0.5], np.float32)
    b, k, s = A.weighted_nms(boxes, kps, scores, iou_threshold=0.3)
    assert len(s) == 2 and s.tolist() == pytest.approx([0.9, 0.5])
    np.testing.assert_allclose(b[0], [0.025, 0, 1.025, 1], atol=1e-6)  # 0.9/1.2 and 0.3/1.2
    np.testing.assert_allclose(k[0, 0], [0.25, 0.25], atol=1e-6)
    np.testing.assert_allclose(b[1], boxes[2])
    e = A.weighted_nms(np.zeros((0, 4)), np.zeros((0, 4, 2)), np.zeros(0))
    assert [x.shape[0] for x in e] == [0, 0, 0]


# -- ROI geometry ------------------------------------------------------------------------------

def test_alignment_rotation_upright_and_lying():
    up = roi_from_alignment(np.array([100.0, 200.0]), np.array([100.0, 150.0]))
    assert up.rotation == pytest.approx(0.0) and up.size == pytest.approx(2 * 50 * 1.25)
    lying = roi_from_alignment(np.array([100.0, 200.0]), np.array([150.0, 200.0]))
    assert lying.rotation == pytest.approx(math.pi / 2)
    # the crop's "up" (towards v = 0) points from the centre to the scale point, on the image
    top = crop_to_image(np.array([128.0, 0.0]), lying, 256)
    assert top[0] > 100 and top[1] == pytest.approx(200.0)


def test_crop_samples_where_crop_to_image_says():
    img = np.zeros((300, 400, 3), np.uint8)
    roi = Roi(210.0, 140.0, 180.0, 0.7)
    uv = np.array([[60.0, 90.0], [200.0, 30.0], [128.5, 128.5]])
    xy = crop_to_image(uv, roi, 256)
    for x, y in xy:
        cv2.circle(img, (int(round(x * 8)), int(round(y * 8))), 8, (255, 255, 255), -1, shift=3)
    c = crop(img, roi, 256)
    for u, v in uv:  # a bright blob around each predicted crop position
        assert c[int(v), int(u)].max() > 100
    np.testing.assert_allclose(image_to_crop(xy, roi, 256), uv, atol=1e-9)
    assert crop(img, roi, 64, border="zero").shape == (64, 64, 3)


def test_hand_roi_points_fingers_up_and_shifts_towards_them():
    wrist, index, pinky = np.array([100.0, 100.0]), np.array([130.0, 95.0]), np.array([130.0, 110.0])
    roi = hand_roi(wrist, index, pinky)
    middle = (2 * index + pinky) / 3
    assert roi.rotation == pytest.approx(math.pi / 2 - math.atan2(-(middle[1] - 100), middle[0] - 100))
    assert roi.cx > middle[0]  # shifted beyond the knuckles, towards the fingers
    assert roi.size == pytest.approx(2 * np.linalg.norm(middle - wrist) * 2.7)


# -- the bundled models ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def detector():
    from smplify.detectors.blazepose import BlazePoseDetector

    return BlazePoseDetector(num_threads=1)


@pytest.fixture(scope="module")
def skier():
    img = cv2.imread(str(SKIER))
    assert img is not None
    return img


def test_protocol_attributes(detector):
    assert detector.name == "blazepose" and detector.layout == "blazepose33"
    assert callable(detector.detect)


def test_skier_one_person_left_right_consistent(detector, skier):
    people = detector.detect(skier, image_path=str(SKIER))
    assert len(people) == 1
    p = people[0]
    lay = get_layout(p.layout)
    assert p.layout == "blazepose33" and p.xy.shape == (33, 2)
    h, w = skier.shape[:2]
    assert (p.xy[:, 0] >= 0).all() and (p.xy[:, 0] < w).all()
    assert (p.xy[:, 1] >= 0).all() and (p.xy[:, 1] < h).all()
    assert 0.5 < p.score <= 1.0 and (p.conf >= 0).all() and (p.conf <= 1).all()
    xy = {j: p.xy[lay.index(j)] for j in lay.joints}
    # the skier faces the camera: her left shoulder/hip are on the image's right
    assert xy["left_shoulder"][0] > xy["right_shoulder"][0]
    assert xy["left_hip"][0] > xy["right_hip"][0]
    assert xy["nose"][1] < xy["left_hip"][1] < xy["left_ankle"][1]
    # the COCO ground truth of this image (000000785) puts the nose at (367, 81), left ankle (466, 362)
    assert np.linalg.norm(xy["nose"] - [367, 81]) < 15
    assert np.linalg.norm(xy["left_ankle"] - [466, 362]) < 25
    assert p.conf[lay.index("left_shoulder")] > 0.5
    coco = p.to_layout("coco17")
    assert coco.conf.shape == (17,) and (coco.conf > 0).all()


def test_skier_mirrored_relabels_the_sides(detector, skier):
    # A mirrored person facing the camera still has the left shoulder on the image's right: the
    # point that was her right shoulder becomes her left one.
    w = skier.shape[1]
    lay = get_layout("blazepose33")
    p = detector.detect(skier)[0]
    m = detector.detect(np.ascontiguousarray(skier[:, ::-1]))[0]
    for a, b in (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"), ("left_knee", "right_knee")):
        ia, ib = lay.index(a), lay.index(b)
        assert m.xy[ia, 0] > m.xy[ib, 0]
        assert abs(m.xy[ia, 0] - (w - p.xy[ib, 0])) < 12, a


def test_hands_layout_and_positions(skier):
    from smplify.detectors.blazepose import BlazePoseDetector

    det = BlazePoseDetector(hands=True, num_threads=1, max_people=1)
    assert det.layout == "blazepose33_hands"
    p = det.detect(skier)[0]
    lay = get_layout(p.layout)
    assert p.xy.shape == (75, 2)
    for side in ("left", "right"):
        root = p.xy[lay.index(f"{side}_hand_root")]
        wrist = p.xy[lay.index(f"{side}_wrist")]
        assert np.linalg.norm(root - wrist) < 25, side
        other = p.xy[lay.index(("right" if side == "left" else "left") + "_wrist")]
        assert np.linalg.norm(root - wrist) < np.linalg.norm(root - other)
        assert p.conf[lay.index(f"{side}_index4")] in (0.0,) or p.conf[lay.index(f"{side}_index4")] >= 0.5


@pytest.mark.parametrize("kind", ["black", "noise", "snow"])
def test_no_person_gives_empty_list(detector, skier, kind):
    rng = np.random.default_rng(0)
    img = {"black": np.zeros((240, 320, 3), np.uint8),
           "noise": rng.integers(0, 256, (240, 320, 3), dtype=np.uint8),
           "snow": np.ascontiguousarray(skier[:, :270])}[kind]
    assert detector.detect(img) == []


def test_odd_inputs(detector, skier):
    assert detector.detect(np.zeros((4, 4, 3), np.uint8)) == []
    gray = cv2.cvtColor(skier, cv2.COLOR_BGR2GRAY)
    assert len(detector.detect(gray)) == 1
    assert len(detector.detect(skier[:, ::-1])) == 1  # a non-contiguous view
    assert len(detector.detect(skier.astype(np.float32) / 255.0)) == 1
    with pytest.raises(InputFileError, match="numpy image"):
        detector.detect(None)
    with pytest.raises(InputFileError, match="shape"):
        detector.detect(np.zeros((10, 10, 5), np.uint8))


def test_options_are_checked():
    from smplify.detectors.blazepose import BlazePoseDetector

    with pytest.raises(ModelFileError, match="not bundled"):
        BlazePoseDetector(model="heavy")
    with pytest.raises(ConfigError):
        BlazePoseDetector(model="huge")
    with pytest.raises(ConfigError):
        BlazePoseDetector(min_score=2.0)
    with pytest.raises(ConfigError):
        BlazePoseDetector(max_people=0)


def test_missing_model_file_names_the_fix():
    from smplify.detectors.bundled_models import bundled_model_path

    with pytest.raises(ModelFileError, match="convert_mediapipe.py"):
        bundled_model_path("no_such_model.onnx")
    assert bundled_model_path("pose_detection.onnx").is_file()


def test_model_files_and_licence_are_bundled():
    models = ROOT / "detectors" / "models"
    total = sum(f.stat().st_size for f in models.glob("*.onnx"))
    assert total < 40e6
    assert "Apache License" in (models / "LICENSE.mediapipe").read_text()
    assert "mediapipe-0.10.21" in (models / "NOTICE").read_text()


@pytest.mark.shared
@pytest.mark.slow
@pytest.mark.parametrize("rel, frame", [("video/pose2sim/multi_person_cam01.mp4", 0),
                                        ("video/sports2d/two_people.mp4", 60)])
def test_two_people_in_shared_videos(detector, rel, frame):
    path = SHARED / "data" / rel
    if not path.is_file():
        pytest.skip(f"{path} not available")
    cap = cv2.VideoCapture(str(path))
    cap.set(cv2.CAP_PROP_POS_FRAMES, frame)
    ok, img = cap.read()
    cap.release()
    assert ok
    people = detector.detect(img)
    assert len(people) >= 2  # pose2sim's frame also shows a third person in the background
    areas = [float((p.bbox[2] - p.bbox[0]) * (p.bbox[3] - p.bbox[1])) for p in people]
    assert areas == sorted(areas, reverse=True)
    a, b = people[:2]
    assert np.linalg.norm(a.xy[0] - b.xy[0]) > 50  # two different people, not one twice


def test_roi_from_hand_landmarks_upright_hand():
    from smplify.detectors.hands import roi_from_hand_landmarks

    xy = np.zeros((21, 2))
    xy[:, 0] = 100 + np.linspace(-10, 10, 21)
    xy[:, 1] = 200 - np.linspace(0, 40, 21)  # wrist at the bottom, fingers up
    xy[0] = (100, 200)
    xy[9] = (100, 180)
    roi = roi_from_hand_landmarks(xy)
    assert roi.rotation == pytest.approx(0.0, abs=1e-9)
    pts = xy[[0, 1, 2, 5, 9, 13, 17]]
    h = np.ptp(pts[:, 1])
    assert roi.cy == pytest.approx(0.5 * (pts[:, 1].min() + pts[:, 1].max()) - 0.1 * h)
    assert roi.size == pytest.approx(2.0 * max(h, np.ptp(pts[:, 0])))


@pytest.mark.shared
@pytest.mark.slow
def test_hand_found_on_a_raised_hand():
    path = SHARED / "data" / "video" / "pose2sim" / "single_person_cam01.mp4"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    from smplify.detectors.blazepose import BlazePoseDetector

    cap = cv2.VideoCapture(str(path))
    cap.set(cv2.CAP_PROP_POS_FRAMES, 50)
    ok, img = cap.read()
    cap.release()
    assert ok
    p = BlazePoseDetector(hands=True, max_people=1, num_threads=1).detect(img)[0]
    lay = get_layout(p.layout)
    i0 = lay.index("right_hand_root")
    assert p.conf[i0] > 0.5
    hand = p.xy[i0:i0 + 21]
    wrist = p.xy[lay.index("right_wrist")]
    forearm = np.linalg.norm(wrist - p.xy[lay.index("right_elbow")])
    assert np.linalg.norm(hand[0] - wrist) < 0.5 * forearm
    assert np.linalg.norm(hand[12] - hand[0]) > 0.3 * forearm  # middle fingertip away from the wrist


def test_blazepose_is_a_detector():
    from smplify.detectors import Detector, create_detector

    det = create_detector("blazepose", max_people=1)
    assert isinstance(det, Detector) and det.name == "blazepose" and det.layout == "blazepose33"
    assert det.detect(np.zeros((64, 64, 3), np.uint8)) == []
