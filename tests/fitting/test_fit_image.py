"""The library as users call it: ``smplify.fit_image`` on a photo, and on an SMPL-family model
file (the library chooses the pose prior for the body's rig), images and video windows alike."""

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import smplify
from smplify.camera import Camera, project_points
from smplify.errors import SmplifyError
from smplify.fitting.config import FitConfig, PriorConfig
from smplify.fitting.objective import build_priors

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "body"))
import smpl_synth  # noqa: E402


def test_fit_image_fits_the_skier():
    res = smplify.fit_image(ROOT / "samples" / "skier.jpg")
    assert len(res.people) == 1 and "detect" in res.timings
    p = res.people[0]
    assert p.ok and p.keypoints2d.layout == "blazepose33"
    assert p.quality.reproj_median_px < 4.0
    assert p.quality.warnings == ()      # a clean fit (whole body in view, well fitted) warns of nothing
    assert 2.0 < float(p.transl[2]) < 20.0


def test_fit_image_silhouette_fits_the_detectors_mask_after_the_search():
    """``silhouette=True`` takes the detector's masks and refits the winner to them; the mask
    alone (``mask="auto"``) leaves the fit as it is without one."""
    path = ROOT / "samples" / "skier.jpg"
    plain, masked = smplify.fit_image(path), smplify.fit_image(path, mask="auto")
    on = smplify.fit_image(path, silhouette=True)
    assert on.people[0].keypoints2d.mask is not None and "silhouette_stage" in on.timings
    assert "silhouette_stage" not in masked.timings
    for k, v in plain.people[0].params().items():
        assert np.array_equal(np.asarray(v), np.asarray(masked.people[0].params()[k])), k
    assert not np.array_equal(on.people[0].params()["pose"], plain.people[0].params()["pose"])


@pytest.fixture(scope="module")
def smpl_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("smpl") / "model.npz"
    smpl_synth.write_npz(path, smpl_synth.make_model("smpl", 300, seed=1))
    return path


def _smpl_people(body, n=1, seed=0):
    """``n`` frames of the model's first layout: a random shape walking slowly across, 4 m away."""
    from smplify.keypoints import Keypoints2D

    g = torch.Generator().manual_seed(seed)
    layout = body.layouts[0]
    p = body.zero_params(n)
    p["shape"] = 0.5 * torch.randn(1, body.num_shape, generator=g).expand(n, -1)
    p["pose"] = 0.1 * torch.randn(1, body.num_pose_joints, 3, generator=g).expand(n, -1, -1)
    p["global_orient"] = torch.tensor([[3.0, 0.0, 0.0]]).expand(n, -1)  # facing the camera, upright
    p["transl"] = torch.tensor([[0.0, 0.2, 4.0]]) + torch.linspace(0, 0.1, n)[:, None] * torch.tensor([[1.0, 0, 0]])
    cam = Camera.from_fov(800, 1000, 55.0)
    with torch.no_grad():
        out = body(**p, layout=layout)
    xy = project_points(out.keypoints, cam.K_tensor()).numpy()
    conf = out.keypoint_valid.numpy().astype(np.float32)
    return cam, [Keypoints2D(layout, xy[i], conf) for i in range(n)]


def test_fit_image_with_a_generated_smpl_file(smpl_file):
    from smplify.body.registry import load_body_model

    spec = f"smpl:{smpl_file}"
    body = load_body_model(spec)
    cam, people = _smpl_people(body)
    img = np.zeros((cam.height, cam.width, 3), np.uint8)
    res = smplify.fit_image(img, model=spec, keypoints=people, camera=cam)
    assert res.body_model == spec and res.people[0].ok
    assert res.people[0].quality.reproj_median_px < 3.0
    # the shipped learned priors are for anny's rig: "auto" takes the L2 pose prior here, the GMM for anny
    assert build_priors(body, FitConfig().priors).status["pose_prior"].startswith("l2 (auto")
    for rig in ("anny", "anny-hands-face"):   # anny's rig, with or without fingers and a face
        assert build_priors(load_body_model(rig), FitConfig().priors).status["pose_prior"] == "gmm"
    # asked for by name, a prior that cannot be had fails loudly
    with pytest.raises(SmplifyError, match="gmm"):
        smplify.fit_image(img, model=spec, keypoints=people, camera=cam,
                          config=FitConfig(priors=PriorConfig(pose_prior="gmm")))


def test_a_video_window_fits_a_generated_smpl_file(smpl_file):
    from smplify.body.registry import load_body_model
    from smplify.video.sequence_fit import SequenceConfig, fit_track_window

    body = load_body_model(f"smpl:{smpl_file}")
    cam, people = _smpl_people(body, n=4, seed=1)
    win = fit_track_window(body, people, [0, 1, 2, 3], cam, FitConfig(), SequenceConfig(window=4), None)
    assert win is not None and all(np.isfinite(v).all() for v in win.params.values())
    with torch.no_grad():
        out = body(**{k: torch.as_tensor(v) for k, v in win.params.items()}, layout=win.layout)
    uv = project_points(out.keypoints, cam.K_tensor()).numpy()
    seen = win.conf > 0
    assert np.median(np.linalg.norm(uv - win.target, axis=-1)[seen]) < 3.0
