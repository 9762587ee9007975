"""Body size: the stature measured on the shaped rest mesh, the height prior, a person's known
height sizing the body (and so its depth), and the depth's uncertainty in the quality."""

import numpy as np
import pytest
import torch

from smplify.api import with_heights
from smplify.body.stature import shape_for_height, stature
from smplify.camera import Camera, project_points
from smplify.errors import ConfigError
from smplify.fitting.config import FitConfig, HypothesesConfig, PriorConfig
from smplify.fitting.fitter import fit_people
from smplify.keypoints import Keypoints2D
from smplify.priors.height_prior import height_stats

CAM = Camera(1100.0, 1100.0, 480.0, 640.0, 960, 1280)
FAST = FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False), hypotheses=HypothesesConfig((0.0,)))


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def test_stature_is_the_rest_mesh_extent(body):
    g = torch.Generator().manual_seed(3)
    shape = body.shape_default[None].repeat(40, 1).clone()
    shape[:, :6] = torch.rand(40, 6, generator=g)
    shape[:, 6:] = torch.rand(40, 9, generator=g) * 2 - 1
    V = body.template.shape[0]
    y = body.template[:, 1] + body.shape_to_coeffs(shape) @ body.blendshapes.view(-1, V, 3)[..., 1]
    assert torch.allclose(stature(body, shape), y.amax(-1) - y.amin(-1), atol=1e-5)
    for h in (1.5, 1.95):
        assert abs(float(stature(body, shape_for_height(body, h)[None])[0]) - h) < 1e-3


def test_height_stats_by_sex():
    mu, sd = height_stats(torch.tensor([0.0, 1.0, 0.5]))
    assert mu[0] > mu[2] > mu[1] and 1.7 < float(mu[0]) < 1.8 and 1.55 < float(mu[1]) < 1.65
    assert (sd > 0.05).all()


def test_a_known_height_is_validated():
    kp = Keypoints2D("coco17", np.zeros((17, 2)), np.ones(17))
    with pytest.raises(ConfigError, match="metres"):
        kp.with_height(180.0)
    with pytest.raises(ConfigError, match="one per person"):
        with_heights([kp, kp], [1.8])
    assert [p.height for p in with_heights([kp, kp], [None, 1.8])] == [None, 1.8]


def test_a_known_height_sizes_the_body_and_its_depth(body):
    from smplify.fitting.init import yaw_rotvec

    shape = shape_for_height(body, 1.90)[None]
    truth_h = float(stature(body, shape)[0])
    z = body.zero_params(1)
    with torch.no_grad():
        out = body(z["pose"], shape, yaw_rotvec(0.3)[None], torch.tensor([[0.2, 0.1, 5.0]]), layout="coco17")
    uv = project_points(out.keypoints, torch.as_tensor(CAM.K(), dtype=torch.float32))[0].numpy()
    kp = Keypoints2D("coco17", uv, np.ones(17))
    known = fit_people(body, [kp.with_height(truth_h)], CAM, FAST).people[0]
    unknown = fit_people(body, [kp], CAM, FAST).people[0]
    h_known = float(stature(body, torch.as_tensor(known.shape)[None])[0])
    h_unknown = float(stature(body, torch.as_tensor(unknown.shape)[None])[0])
    assert abs(h_known - truth_h) < 0.01 * truth_h
    assert abs(h_unknown - truth_h) > 0.03 * truth_h     # the prior alone guesses an average adult
    z_true = float(out.joints[0, 0, 2])
    assert abs(float(known.transl[2]) - float(unknown.transl[2])) > 0.1
    assert abs(float(body(**{k: torch.as_tensor(v)[None] for k, v in known.params().items()}).joints[0, 0, 2])
               - z_true) < 0.03 * z_true
    # the size prior's uncertainty, in metres of depth: tight with the height given
    assert 0.0 < known.quality.depth_sd_m < 0.05 < unknown.quality.depth_sd_m < 0.5
    assert "depth_sd_m" in known.quality.to_dict()
