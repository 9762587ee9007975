"""Sequence fitting: the smoothness term (gradcheck, what it penalises), windows chaining."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synth  # noqa: E402

from smplify.video.sequence_fit import SequenceConfig, fit_track_window, smoothness_term  # noqa: E402


def _params(M, J=4, K=5, dtype=torch.float64, seed=0):
    g = torch.Generator().manual_seed(seed)
    return ({"pose": 0.3 * torch.randn(M, J, 3, generator=g, dtype=dtype),
             "shape": torch.zeros(M, 2, dtype=dtype),
             "global_orient": torch.randn(M, 3, generator=g, dtype=dtype),
             "transl": torch.randn(M, 3, generator=g, dtype=dtype)},
            torch.randn(M, K, 3, generator=g, dtype=dtype))


def test_smoothness_gradcheck_float64():
    seq = SequenceConfig(keypoints=0.5, pose=0.3, orient=0.2, transl=1.0)
    M = 4
    p, kp = _params(M)
    pre_p, pre_kp = _params(2, seed=1)
    prefix = {"pose": pre_p["pose"], "global_orient": pre_p["global_orient"], "transl": pre_p["transl"],
              "keypoints3d": pre_kp}
    term = smoothness_term(seq, M, prefix, torch.tensor([True, True, False, True, True]))

    def f(pose, go, tr, k):
        return term({"pose": pose, "shape": p["shape"], "global_orient": go, "transl": tr},
                    SimpleNamespace(keypoints=k))

    args = tuple(t.clone().requires_grad_(True) for t in (p["pose"], p["global_orient"], p["transl"], kp))
    assert torch.autograd.gradcheck(f, args, eps=1e-6, atol=1e-4)


def test_smoothness_is_zero_for_constant_velocity_and_counts_the_boundary():
    seq = SequenceConfig(keypoints=1.0, pose=1.0, orient=1.0, transl=1.0)
    M = 5
    t = torch.arange(M, dtype=torch.float64)[:, None]
    p = {"pose": torch.zeros(M, 2, 3, dtype=torch.float64), "shape": torch.zeros(M, 1, dtype=torch.float64),
         "global_orient": torch.zeros(M, 3, dtype=torch.float64) + torch.tensor([0.0, 0.1, 0.0], dtype=torch.float64),
         "transl": 0.01 * t * torch.tensor([[1.0, 0.0, 0.5]], dtype=torch.float64)}
    out = SimpleNamespace(keypoints=p["transl"][:, None, :].repeat(1, 3, 1))
    valid = torch.ones(3, dtype=torch.bool)
    e = smoothness_term(seq, M, None, valid)(p, out)
    assert e.shape == (M,) and float(e.sum()) < 1e-12
    # the previous window's last two frames continue the motion: still zero; a jump is not
    tp = 0.01 * torch.tensor([[-2.0], [-1.0]], dtype=torch.float64) * torch.tensor([[1.0, 0.0, 0.5]], dtype=torch.float64)
    pre = {"pose": p["pose"][:2], "global_orient": p["global_orient"][:2],
           "transl": tp, "keypoints3d": tp[:, None, :].repeat(1, 3, 1)}
    assert float(smoothness_term(seq, M, pre, valid)(p, out).sum()) < 1e-12
    pre["transl"] = pre["transl"] - 0.05
    assert float(smoothness_term(seq, M, pre, valid)(p, out).sum()) > 1.0


@pytest.fixture(scope="module")
def walk():
    from smplify.body.registry import load_body_model
    from smplify.camera import Camera
    from smplify.keypoints import Keypoints2D

    body = load_body_model("anny")
    table = synth.people_keypoints(8, 1, seed=3)
    people = [Keypoints2D("coco17", *row[0]) for row in table]
    return body, people, Camera.from_fov(synth.W, synth.H)


def test_windows_share_one_shape_and_chain(walk):
    body, people, cam = walk
    cfg, seq = synth.fast_configs()
    seq = SequenceConfig(window=4, shape_frames=4, first_stages=seq.first_stages, stages=seq.stages)
    w1 = fit_track_window(body, people[:4], [0, 1, 2, 3], cam, cfg, seq, None)
    assert w1.params["pose"].shape[0] == 4
    assert np.ptp(w1.params["shape"], axis=0).max() == 0  # one shape for the window
    assert cfg.fixed_shape is None and not w1.params["shape"][:, 6:].any()  # anny's local changes held
    assert w1.state.last_step == 3 and w1.state.transl.shape == (2, 3)
    # 4 detected frames: the shape froze; a missed frame in the next window is in-filled
    w2 = fit_track_window(body, [people[4], None, people[6], people[7]], [4, 5, 6, 7], cam, cfg, seq, w1.state)
    assert w2.detected.tolist() == [True, False, True, True]
    np.testing.assert_array_equal(w2.params["shape"][0], w1.params["shape"][0])
    assert (w2.conf[1] == 0).all()
    # the in-filled frame lies between its neighbours
    tx = w2.params["transl"][:, 0]
    assert min(tx[0], tx[2]) - 0.05 < tx[1] < max(tx[0], tx[2]) + 0.05
    # and the fit follows the person: reprojection within a few pixels
    from smplify.video.sequence_fit import keypoints_in_layout

    xyz, _ = keypoints_in_layout(body, w2.params, w2.layout, "coco17")
    uv = xyz[..., :2] / xyz[..., 2:] * cam.fx + np.array([cam.cx, cam.cy])
    err = np.linalg.norm(uv[[0, 2, 3]] - np.stack([people[i].xy for i in (4, 6, 7)]), axis=-1)
    assert np.median(err) < 6.0


def test_a_hands_face_body_fits_windows_with_its_face_units(walk):
    """``--model anny-hands-face`` on a video: the window starts from the reference fit (SMPLify-X
    mode, face units included) and fits with them (a KeyError on ``face_units`` before)."""
    from smplify.body.registry import load_body_model

    _, people, cam = walk
    hf = load_body_model("anny-hands-face")
    cfg, seq = synth.fast_configs()
    seq = SequenceConfig(window=4, shape_frames=4, first_stages=seq.first_stages, stages=seq.stages)
    w = fit_track_window(hf, people[:4], [0, 1, 2, 3], cam, cfg, seq, None)
    assert w.params["pose"].shape == (4, hf.num_pose_joints, 3)
    assert w.params["face_units"].shape == (4, len(hf.face_unit_names))
    # no face points: near neutral (the window's stages free every block, and the body's nose,
    # eyes and ears lie on the face's mesh: a few hundredths here)
    assert np.abs(w.params["face_units"]).max() < 0.1
