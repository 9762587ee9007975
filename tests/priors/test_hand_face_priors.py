"""Finger limits and coupling, the face-unit prior: zero where anatomy allows, growing outside."""

from __future__ import annotations

import math

import pytest
import torch

from smplify.body import load_body_model
from smplify.priors.face_prior import FacePrior
from smplify.priors.hand_prior import DIP_PIP_RATIO, LIMITS_DEG, HandPrior


@pytest.fixture(scope="module")
def model():
    return load_body_model("anny-hands-face")


@pytest.fixture(scope="module")
def prior(model):
    return HandPrior(model)


def _flex(model, prior, bone: str, deg: float, pose=None):
    pose = torch.zeros(1, model.num_pose_joints, 3) if pose is None else pose
    i = prior.joint_names.index(bone)
    pose[0, prior.rows[i]] = prior.frames_t[i].T @ torch.tensor([math.radians(deg), 0.0, 0.0])
    return pose


def test_covers_every_finger_bone(model, prior):
    assert set(prior.joint_names) == set(model.hand_joint_names["left"] + model.hand_joint_names["right"])
    assert len(LIMITS_DEG) == 32


def test_limits(model, prior):
    assert prior.limits(torch.zeros(1, 59, 3)).item() == 0.0
    inside = _flex(model, prior, "finger3-2.L", 80.0)       # PIP 80 of 0..100
    assert prior.limits(inside).item() == pytest.approx(0.0, abs=1e-10)
    over = _flex(model, prior, "finger3-2.L", 120.0)
    back = _flex(model, prior, "finger3-2.L", -20.0)
    assert prior.limits(over).item() == pytest.approx(math.radians(20) ** 2, rel=1e-3)
    assert prior.limits(back).item() == pytest.approx(math.radians(20) ** 2, rel=1e-3)
    # sideways bending of a hinge joint is limited to +-8 degrees
    side = torch.zeros(1, 59, 3)
    i = prior.joint_names.index("finger2-3.R")
    side[0, prior.rows[i]] = prior.frames_t[i].T @ torch.tensor([0.0, 0.0, math.radians(18)])
    assert prior.limits(side).item() == pytest.approx(math.radians(10) ** 2, rel=1e-3)


def test_coupling(model, prior):
    pose = _flex(model, prior, "finger4-2.L", 60.0)
    assert prior.coupling(pose).item() == pytest.approx((DIP_PIP_RATIO * math.radians(60)) ** 2, rel=1e-4)
    pose = _flex(model, prior, "finger4-3.L", 40.0, pose)
    assert prior.coupling(pose).item() == pytest.approx(0.0, abs=1e-10)
    g = torch.zeros(2, 59, 3, dtype=torch.float64, requires_grad=True)
    p = HandPrior(model).double()
    assert torch.autograd.gradcheck(lambda x: p(x + 0.3), (g,), eps=1e-6, atol=1e-6)


def test_face_prior():
    names = ("jawOpen", "eyeBlinkLeft", "eyeBlinkRight")
    fp = FacePrior(names)
    assert fp(torch.zeros(1, 3)).item() == 0.0
    assert fp(torch.tensor([[0.5, 0.0, 0.0]])).item() == pytest.approx(0.25)
    assert fp(torch.tensor([[1.5, 0.0, 0.0]])).item() > 20       # outside the unit's range
    assert fp(torch.tensor([[0.0, 0.4, 0.0]]), symmetry=1.0).item() == pytest.approx(0.16 + 0.16)


def test_face_prior_holds_the_units_a_2d_face_cannot_show(model):
    from smplify.priors.face_prior import SHOWN_UNITS

    names = model.face_unit_names
    assert set(SHOWN_UNITS) <= set(names) and "mouthClose" not in SHOWN_UNITS and "tongueOut" not in SHOWN_UNITS
    fp = FacePrior(names)
    u = torch.zeros(2, len(names))
    u[0, names.index("jawOpen")] = 0.5
    u[1, names.index("mouthClose")] = 0.5   # undoes jawOpen's lips: held at neutral
    e = fp(u)
    assert e[0].item() == pytest.approx(0.25)
    assert e[1].item() == pytest.approx(100 * 0.25)
    assert FacePrior(names, shown=None)(u)[1].item() == pytest.approx(0.25)


def test_hinge_pulls_twist_and_hinge_abduction_not_flexion(model, prior):
    def local_pose(bone, axis, deg):
        pose = torch.zeros(1, model.num_pose_joints, 3)
        i = prior.joint_names.index(bone)
        v = torch.zeros(3)
        v[axis] = math.radians(deg)
        pose[0, prior.rows[i]] = prior.frames_t[i].T @ v
        return pose

    r5 = math.radians(5) ** 2
    assert prior.hinge(local_pose("finger3-2.L", 0, 60.0)).item() == pytest.approx(0.0, abs=1e-10)  # flexion free
    assert prior.hinge(local_pose("finger3-2.L", 1, 5.0)).item() == pytest.approx(r5, rel=1e-3)     # twist
    assert prior.hinge(local_pose("finger3-2.L", 2, 5.0)).item() == pytest.approx(r5, rel=1e-3)     # PIP: a hinge
    assert prior.hinge(local_pose("finger3-1.L", 2, 5.0)).item() == pytest.approx(0.0, abs=1e-10)  # MCP spreads
    pose = local_pose("finger3-2.L", 1, 5.0)
    assert prior(pose, 1.0, 1.0, 2.0).item() == pytest.approx(prior(pose).item() + 2 * r5, rel=1e-3)


def test_curled_hand_is_a_flexion_inside_the_limits(model, prior):
    """:meth:`HandPrior.curled` (the hands stage's start): the finger MCPs and PIPs and the thumb's
    MCP and IP at the given flexion, the DIPs at 2/3 of it; from rest, no limit, coupling or
    hinge energy."""
    pose = prior.curled(torch.zeros(1, model.num_pose_joints, 3), 20.0)
    local = torch.rad2deg(prior.local(pose))[0]
    names = prior.joint_names
    for bone, want in (("finger3-1.L", 20.0), ("finger3-2.R", 20.0), ("finger3-3.L", 20.0 * DIP_PIP_RATIO),
                       ("finger1-2.R", 20.0), ("finger1-3.L", 20.0), ("LThumb", 0.0), ("RightFingerBase", 0.0)):
        assert local[names.index(bone), 0].item() == pytest.approx(want, abs=1e-3), bone
    assert local[:, 1:].abs().max().item() < 1e-3
    assert prior(pose, 1.0, 1.0, 1.0).item() == pytest.approx(0.0, abs=1e-8)
    # the palm, the thumb's CMC and the curled bones' other axes keep the pose they are given
    start = _flex(model, prior, "LThumb", 10.0)
    i = prior.joint_names.index("finger3-1.L")
    start[0, prior.rows[i]] = prior.frames_t[i].T @ torch.tensor([0.0, 0.0, math.radians(15)])
    local = torch.rad2deg(prior.local(prior.curled(start, 20.0)))[0]
    assert local[names.index("LThumb"), 0].item() == pytest.approx(10.0, abs=1e-3)
    assert local[i].tolist() == pytest.approx([20.0, 0.0, 15.0], abs=1e-3)
