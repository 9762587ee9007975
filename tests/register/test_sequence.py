"""register_sequence on a short synthetic walk: one shape for the whole sequence, each frame's fit
follows the body's motion (tracking from the previous frame), frame by frame without one shape."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from smplify.errors import InputFileError
from smplify.register import RegisterConfig
from smplify.register.config import default_stages
from smplify.register.inputs import scan_from_arrays
from smplify.register.sequence import register_sequence

STEP = np.array([0.03, 0.0, 0.01])   # metres the body moves each frame
TURN = 12.0                            # degrees it turns each frame


def _quick() -> RegisterConfig:
    """Few samples and iterations, the mean pose as the only start (the walk's pose), 2 yaws fitted."""
    st = default_stages()
    return RegisterConfig(landmarks="off", fit_points=800, dense_points=2500, model_points=600, start_poses=1,
                          start_keep=2, stages=tuple(dataclasses.replace(s, iters=max(5, s.iters // 5)) for s in st))


@pytest.fixture(scope="module")
def walk():
    """4 frames: the mean pose turned 30 degrees, then TURN more and STEP further each frame,
    the left arm swinging a little; one shape (``shape[4] = 0.7``); 2500-point clouds with 2 mm noise, in metres."""
    import trimesh

    from smplify.body import load_body_model
    from smplify.fitting.terms import mean_pose

    body = load_body_model("anny")
    rng = np.random.default_rng(0)
    scans, truth = [], []
    for t in range(4):
        p = body.zero_params(1)
        p["pose"] = mean_pose(body)[None].clone()
        p["pose"][0, body.joint_names.index("LeftArm") - 1, 0] += 0.1 * t
        p["shape"][0, 4] = 0.7
        p["global_orient"][0] = torch.tensor([0.0, math.radians(30 + TURN * t), 0.0])
        p["transl"][0] = torch.tensor(t * STEP, dtype=torch.float32)
        with torch.no_grad():
            v = body(**p, vertices=True).vertices[0].double().numpy()
        pts, _ = trimesh.sample.sample_surface(trimesh.Trimesh(v, body.faces.numpy(), process=False), 2500, seed=t)
        scans.append(scan_from_arrays(pts + rng.normal(0, 0.002, pts.shape), units="m", up="+y"))
        truth.append(v)
    return body, scans, np.stack(truth)


def _per_frame_mm(r, truth):
    return np.linalg.norm(r.vertices - truth, axis=-1).mean(-1) * 1000


def test_one_shape_and_every_frame_follows_the_body(walk):
    body, scans, truth = walk
    r = register_sequence(scans, config=_quick(), smooth=True, refine_iters=10)
    T, V = truth.shape[:2]
    assert r.vertices.shape == (T, V, 3) and np.isfinite(r.vertices).all()
    assert r.params["shape"].shape == (len(body.shape_names),)          # one shape for the sequence
    assert r.params["pose"].shape[0] == T and r.params["transl"].shape == (T, 3)
    # every frame's mesh is that one shape posed: re-posing it gives the fit's vertices
    with torch.no_grad():
        shape = torch.as_tensor(r.params["shape"])[None].expand(T, -1)
        v = body(torch.as_tensor(r.params["pose"]), shape, torch.as_tensor(r.params["global_orient"]),
                 torch.as_tensor(r.params["transl"]), vertices=True).vertices.numpy()
    assert np.abs(v - r.vertices).max() < 1e-5
    err = _per_frame_mm(r, truth)
    # each frame on its own body (the quick schedule lags the turn: 2 / 12 / 24 / 35 mm; every
    # frame started from the first frame's fit instead: 4 / 20 / 65 / 124 mm)
    assert err.max() < 50.0, err
    # the fit moves with the body: frame-to-frame centroid steps close to the truth's
    steps = np.diff(r.vertices.mean(1), axis=0)
    assert np.abs(steps - np.diff(truth.mean(1), axis=0)).max() < 0.01, steps
    assert r.first.params["shape"].shape == (len(body.shape_names),)     # the first frame's own fit


def test_frame_by_frame_keeps_a_shape_per_frame(walk):
    body, scans, truth = walk
    r = register_sequence(scans[:2], config=_quick(), smooth=False)
    assert r.params["shape"].shape == (2, len(body.shape_names))
    assert _per_frame_mm(r, truth[:2]).max() < 30.0


def test_a_sequence_needs_two_scans(walk):
    _, scans, _ = walk
    with pytest.raises(InputFileError, match="at least two"):
        register_sequence(scans[:1], config=_quick())


def test_tracking_refinds_its_landmarks_and_pairs_every_frame(monkeypatch):
    """A track started from the previous frame's fit alone drifted off the body (v2v 12 -> 99 mm
    over the benchmark's 30-frame walk): every frame detects its own landmarks, and the track's
    stages weigh them as the single-scan coarse and body stages do, with live closest points."""
    import smplify.register.sequence as seq

    cfg = RegisterConfig()
    stages = seq._track_stages(cfg)
    assert [s.name for s in stages] == ["track_coarse", "track_body", "track_fine"]
    assert all(s.live and s.keep == 0 for s in stages)
    assert dict(stages[0].weights)["scan_landmarks"] == dict(cfg.stages[-3].weights)["scan_landmarks"] > 0.1
    calls = []
    monkeypatch.setattr(seq, "get_landmarks", lambda f, mode, notes: calls.append(f) or f"lm{f}")
    assert seq._frame_landmarks([0, 1, 2], "first", "auto", []) == ["first", "lm1", "lm2"]
    assert calls == [1, 2]
    assert seq._frame_landmarks([0, 1], "first", "off", []) == ["first", None]
