"""The floor: the soft contact height, one floor per image at its people's median contact height,
and the step off by default, on with with_floor."""

import numpy as np
import pytest
import torch

from smplify.fitting.config import FitConfig
from smplify.fitting.floor import floor_rows, with_floor
from smplify.fitting.terms.floor import contact_height
from smplify.keypoints import get_layout


def test_contact_height_is_the_lowest_masked_point():
    kp = torch.tensor([[[0.0, 1.0, 3.0], [0.0, 0.2, 3.0], [0.0, 2.0, 3.0]]])   # +y down: 2.0 is lowest
    up = torch.tensor([[0.0, -1.0, 0.0]])
    assert abs(float(contact_height(kp, up, torch.tensor([[True, True, True]]))) + 2.0) < 1e-3
    assert abs(float(contact_height(kp, up, torch.tensor([[True, True, False]]))) + 1.0) < 1e-3


_RISE = {"ankle": 0.0, "knee": 0.5, "hip": 0.9, "wrist": 1.0, "elbow": 1.2, "shoulder": 1.4}


def _people(feet_y, layout="coco17"):
    """Upright people (shoulders 1.4 m above the ankles, the face 1.6 m) whose ankles are at
    camera ``y = feet_y`` (+y down), one behind the other."""
    names = get_layout(layout).joints
    rise = [next((r for k, r in _RISE.items() if k in n), 1.6) for n in names]
    kp = torch.tensor([[[0.0, y - r, 4.0 + i] for r in rise] for i, y in enumerate(feet_y)])
    data = {"conf": torch.ones(len(feet_y), len(names)),
            "joint_class": torch.zeros(len(feet_y), len(names), dtype=torch.long),
            "gravity_weight": torch.ones(len(feet_y))}
    return kp, data


def test_one_floor_per_image_at_the_median():
    kp, data = _people([1.5, 1.6, 2.4, 1.0])
    rows = floor_rows(kp, data, [0, 0, 0, 1], "coco17")
    assert torch.allclose(rows["floor_up"], torch.tensor([0.0, -1.0, 0.0]).expand(4, 3), atol=1e-5)
    h = rows["floor_height"]
    assert abs(float(h[0]) + 1.6) < 0.02 and float(h[0]) == float(h[1]) == float(h[2])   # median of 3, not the outlier
    assert abs(float(h[3]) + 1.0) < 0.02                                               # its own image


def test_the_step_is_off_unless_the_last_stage_weights_it():
    assert FitConfig().stages[-1].weights.get("floor", 0.0) == 0.0
    cfg = with_floor(FitConfig(), 2.0)
    assert cfg.stages[-1].weights["floor"] == 2.0 and cfg.stages[0].weights.get("floor", 0.0) == 0.0


def test_people_of_an_image_are_refitted_on_its_floor():
    from smplify.body.registry import load_body_model
    from smplify.camera import Camera
    from smplify.fitting.config import HypothesesConfig, PriorConfig
    from smplify.fitting.fitter import fit_images
    from smplify.keypoints import Keypoints2D

    body = load_body_model("anny")
    cam = Camera(1000.0, 1000.0, 640.0, 480.0, 1280, 960)
    fast = FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False), hypotheses=HypothesesConfig((0.0,)))
    kp, _ = _people([1.5, 1.5])
    people = [Keypoints2D("coco17", (kp[i, :, :2] / kp[i, :, 2:] * 1000 + torch.tensor([640.0 + 150 * i, 480.0])).numpy(),
                          np.ones(17)) for i in range(2)]
    res = fit_images(body, [(people, cam, None)], with_floor(fast, 4.0))[0]
    assert all(p.ok for p in res.people) and "floor" in res.timings
    assert "floor" not in fit_images(body, [(people, cam, None)], fast)[0].timings
