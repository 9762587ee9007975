"""Face mesh and hand search: ROI geometry, and the detector's face and 3D points on the skier."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from smplify.detectors.blazepose_roi import crop_to_image, roi_from_alignment
from smplify.detectors.faces import face_roi_from_pose, roi_from_points
from smplify.detectors.hands import _palm_to_hand_roi, forearm_rois
from smplify.keypoints import get_layout

SKIER = Path(__file__).resolve().parents[2] / "samples" / "skier.jpg"


def test_roi_from_points_turns_the_eye_line_horizontal():
    eyes = np.array([[10.0, 10.0], [20.0, 20.0]])  # a 45-degree eye line (y down)
    roi = roi_from_points(eyes, eyes[0], eyes[1], 1.0)
    # the crop's x axis runs along the eye line
    a, b = crop_to_image(np.array([[0.0, 32.0], [64.0, 32.0]]), roi, 64)
    d = (b - a) / np.linalg.norm(b - a)
    np.testing.assert_allclose(d, [math.sqrt(0.5), math.sqrt(0.5)], atol=1e-9)
    assert roi.size == pytest.approx(math.hypot(10, 10))
    assert (roi.cx, roi.cy) == pytest.approx((15.0, 15.0))


def test_face_roi_needs_both_eyes():
    xy = np.zeros((33, 2))
    xy[:11] = np.stack([np.linspace(40, 60, 11), np.full(11, 30.0)], 1)
    conf = np.ones(33)
    assert face_roi_from_pose(xy, conf) is not None
    conf[2] = 0.1  # left eye unsure: a face seen from the side or behind
    assert face_roi_from_pose(xy, conf) is None


def test_forearm_rois_point_the_hand_up_and_lie_beyond_the_wrist():
    elbow, wrist = np.array([100.0, 100.0]), np.array([140.0, 100.0])  # forearm pointing right
    rois = forearm_rois(wrist, elbow)
    assert [r.size for r in rois] == pytest.approx([60.0, 88.0])
    assert rois[0].cx == pytest.approx(156.0) and rois[0].cy == pytest.approx(100.0)
    assert rois[0].rotation == pytest.approx(roi_from_alignment(elbow, wrist).rotation)
    up = crop_to_image(np.array([[32.0, 0.0]]), rois[0], 64)[0]  # the crop's top edge centre
    assert up[0] > rois[0].cx  # "up" in the crop is along elbow -> wrist
    assert forearm_rois(wrist, wrist) == []


def test_palm_to_hand_roi_extends_towards_the_fingers():
    corners = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    roi = _palm_to_hand_roi(corners, np.array([5.0, 10.0]), np.array([5.0, 2.0]))  # fingers up
    assert roi.size == pytest.approx(26.0)
    assert roi.cy == pytest.approx(0.0) and roi.cx == pytest.approx(5.0)  # shifted half a box up


@pytest.fixture(scope="module")
def skier_people():
    from smplify.detectors.blazepose import BlazePoseDetector

    det = BlazePoseDetector(max_people=1, hands=True, face=True)
    return det, det.detect(cv2.imread(str(SKIER)))


@pytest.mark.slow
def test_skier_face_mesh_and_3d_points(skier_people):
    det, people = skier_people
    assert det.layout == "blazepose33_hands_face468" and len(people) == 1
    p = people[0]
    lay = get_layout(p.layout)
    i0 = lay.index("mp_face0")
    face, conf = p.xy[i0:i0 + 468], p.conf[i0:i0 + 468]
    assert conf.min() > 0.5
    # the mesh lies around the body's face points
    body_face = p.xy[:11]
    lo, hi = body_face.min(0), body_face.max(0)
    centre = 0.5 * (face.min(0) + face.max(0))
    assert (centre > lo - 5).all() and (centre < hi + 5).all()
    size = (face.max(0) - face.min(0)).max()
    assert 0.8 * (hi - lo).max() < size < 3.0 * (hi - lo).max()
    # 3D: every point carried, the face's nose tip at the body's nose, a head-sized mesh
    p3 = p.points3d
    assert p3.xyz.shape == (len(lay), 3) and p3.frame == "camera_axes"
    np.testing.assert_allclose(p3.xyz[i0 + 1], p3.xyz[0], atol=1e-6)
    extent = np.ptp(p3.xyz[i0:i0 + 468, :2], axis=0).max()
    assert 0.08 < extent < 0.35
