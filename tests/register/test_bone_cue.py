"""A single-view scan's bone cue: the detector's world landmarks turned into the scan's frame
(and un-mirrored), the term that compares the body's bones with them, and where they apply."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from smplify.camera import Camera
from smplify.fitting.terms.scan_bone_directions import ScanBoneDirections
from smplify.keypoints import Keypoints2D
from smplify.keypoints.points3d import Keypoints3D
from smplify.register.bone_cue import LIMB_BONES, _units, bone_cue, sensor_camera
from smplify.register.landmarks import LANDMARK_NAMES, Landmarks
from smplify.register.landmarks_auto import FLIP
from smplify.register.render_mesh import look_at


def _skeleton(rng) -> np.ndarray:
    """``(33, 3)`` a person-sized cloud of BlazePose-33 points, the left arm raised sideways."""
    X = rng.normal(0, 0.15, (33, 3)) + np.array([0.0, 1.0, 0.0])
    n = LANDMARK_NAMES.index
    X[n("left_shoulder")], X[n("left_elbow")], X[n("left_wrist")] = [0.2, 1.4, 0], [0.45, 1.5, 0.1], [0.7, 1.7, 0.2]
    X[n("right_shoulder")], X[n("right_elbow")], X[n("right_wrist")] = [-0.2, 1.4, 0], [-0.25, 1.1, 0], [-0.3, 0.8, 0]
    return X


def _detected(X, R, eye, cam, mirrored: bool):
    c = (X - eye) @ R.T
    uv = c @ cam.K().T
    uv = uv[:, :2] / uv[:, 2:]
    xyz = c - c.mean(0)                                   # world landmarks: the camera's axes, centred
    if mirrored:
        uv, xyz = uv[FLIP], xyz[FLIP]
    p3 = Keypoints3D("blazepose33", xyz.astype(np.float32), np.ones(33, np.float32), frame="camera_axes")
    return Keypoints2D("blazepose33", uv.astype(np.float32), np.ones(33, np.float32), points3d=p3)


@pytest.mark.parametrize("mirrored", [False, True])
def test_cue_in_the_scan_frame_and_unmirrored(mirrored):
    X = _skeleton(np.random.default_rng(0))
    cam = Camera.from_fov(300, 400, 40.0)
    eye = np.array([2.0, 1.2, 3.0])
    R = look_at(eye, X.mean(0))
    dirs, conf = bone_cue(_detected(X, R, eye, cam, mirrored), cam.K(), R, eye, X, FLIP)
    truth = _units(X)
    cos = (dirs * truth).sum(1)
    assert dirs.shape == (LIMB_BONES, 3) and (conf == 1).all()
    assert cos.min() > np.cos(np.radians(5))     # only the off-centre ray turn is approximated


def test_sensor_view_on_the_sensor_side_at_the_ring_distance():
    pts = np.random.default_rng(1).normal(0, 0.2, (500, 3)) + [0, 1, -3]
    centre = 0.5 * sum(np.percentile(pts, [1, 99], axis=0))
    R, eye = sensor_camera(pts, np.zeros(3), centre + [3.0, 0, 0])
    assert np.linalg.norm(eye - centre) == pytest.approx(3.0)
    assert (eye - centre) @ (np.zeros(3) - centre) > 0.99 * 3.0 * np.linalg.norm(centre)
    assert R[2] @ (centre - eye) > 0                                 # looking at the scan


def _ev(kp, q, c):
    out = SimpleNamespace(keypoints=kp, layout="blazepose33", keypoint_valid=None)
    return SimpleNamespace(out=out, data={"scan_bone_dir": q, "scan_bone_conf": c})


def test_term_zero_on_the_guess_bounded_far_from_it_and_off_without_confidence():
    X = torch.as_tensor(_skeleton(np.random.default_rng(2)), dtype=torch.float32)[None]
    q = torch.as_tensor(_units(X[0].numpy()), dtype=torch.float32)[None]
    c = torch.ones(1, LIMB_BONES)
    t = ScanBoneDirections()
    assert t.energy(_ev(X, q, c), 1.0).item() == pytest.approx(0.0, abs=1e-6)
    far = t.energy(_ev(X, -q, c), 1.0).item()
    assert 0.5 * LIMB_BONES < far < LIMB_BONES                   # opposite: near the ceiling of 1 a bone
    c0 = c.clone()
    c0[0, 1] = 0.0
    q1 = q.clone()
    q1[0, 1] = -q1[0, 1]                                         # a wrong guess on a bone with no confidence
    assert t.energy(_ev(X, q1, c0), 1.0).item() == pytest.approx(0.0, abs=1e-6)
    Xg = X.clone().requires_grad_(True)
    t.energy(_ev(Xg, q1, c), 1.0).sum().backward()
    assert torch.isfinite(Xg.grad).all() and Xg.grad.abs().sum() > 0


def test_rows_and_weight_only_where_a_scan_carries_the_cue():
    from smplify.register.config import default_stages
    from smplify.register.fit import stage_config
    from smplify.register.scan_problem import frame_rows

    samples = SimpleNamespace(fit_points=np.zeros((5, 3)), dense_points=np.zeros((5, 3)),
                              dense_normals=np.zeros((5, 3)))
    lm = Landmarks(np.zeros((33, 3)), np.ones(33), "auto")
    idx = torch.arange(4)
    assert "scan_bone_dir" not in frame_rows([samples], [None], [lm], idx)
    lm.bone_dir, lm.bone_conf = np.ones((LIMB_BONES, 3), np.float32), np.ones(LIMB_BONES, np.float32)
    rows = frame_rows([samples], [np.zeros(3)], [lm], idx)
    assert rows["scan_bone_dir"].shape == (1, LIMB_BONES, 3)
    st = default_stages()[1]
    assert stage_config(st, True, True).weights["scan_bone_directions"] > 0
    assert stage_config(st, True, False).weights["scan_bone_directions"] == 0.0

