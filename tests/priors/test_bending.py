"""Bending prior and the rig-derived hinge axes (synthetic SMPL-like chains and anny)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from chain_body import ChainBody, smpl_family_body
from smplify.priors.bending import BendingPrior, twist_angle
from smplify.priors.rig_axes import derive_hinge_axes, find_hinge_joints


@pytest.fixture(scope="module")
def anny():
    from smplify.body.registry import load_body_model
    return load_body_model("anny")


def _bent(body, axes, hinge: str, angle: float, batch: int = 1) -> torch.Tensor:
    """Pose with one hinge rotated by ``angle`` about its derived parameter axis."""
    pose = torch.zeros(batch, body.num_pose_joints, 3)
    a = next(x for x in axes if x.hinge == hinge)
    pose[:, a.joint_index - 1] = torch.tensor(a.axis_param, dtype=torch.float32) * angle
    return pose


def _child(body, pose, a):
    p = body.zero_params(pose.shape[0])
    return body(pose, p["shape"], p["global_orient"], p["transl"]).joints[:, a.child_index]


def test_finds_hinges_by_name():
    b = ChainBody()
    found = find_hinge_joints(b.joint_names, b.parents)
    names = {h: b.joint_names[j] for h, (_p, j, _c) in found.items()}
    assert names == {"left_elbow": "left_elbow", "right_elbow": "right_elbow",
                     "left_knee": "left_knee", "right_knee": "right_knee"}
    assert b.joint_names[found["left_knee"][2]] == "left_ankle"
    assert b.joint_names[found["right_elbow"][0]] == "right_shoulder"


@pytest.mark.parametrize("frames", ["model", "random"])
def test_synthetic_smpl_axes(frames):
    """T-pose SMPL-like chain: knees flex about +x, left elbow about -y, right elbow about +y;
    in bone-aligned parameter frames the derived parameter axis still flexes the joint."""
    body = ChainBody(frames=frames)
    axes = {a.hinge: a for a in derive_hinge_axes(body)}
    expect = {"left_knee": (1, 0, 0), "right_knee": (1, 0, 0),
              "left_elbow": (0, -1, 0), "right_elbow": (0, 1, 0)}
    for hinge, e in expect.items():
        assert np.dot(axes[hinge].axis_model, e) > 0.99, hinge
        assert abs(axes[hinge].rest_flexion) < math.radians(8)
        if frames == "model":
            np.testing.assert_allclose(axes[hinge].axis_param, axes[hinge].axis_model, atol=1e-4)
    for hinge, a in axes.items():
        rest = _child(body, torch.zeros(1, 23, 3), a)
        bent = _child(body, _bent(body, axes.values(), hinge, 0.6), a)
        dz = float(bent[0, 2] - rest[0, 2])
        assert (dz > 0.05) if "elbow" in hinge else (dz < -0.05), (hinge, dz)


def test_anny_axes_match_anatomy(anny):
    """anny: natural elbow flexion brings the hand up in front toward the shoulder, natural knee
    flexion swings the heel back toward the buttock."""
    axes = derive_hinge_axes(anny)
    assert [a.joint_name for a in axes] == ["LeftForeArm", "RightForeArm", "LeftLeg", "RightLeg"]
    rest_j = anny(**anny.zero_params(1)).joints
    for a in axes:
        assert np.linalg.norm(a.axis_param) == pytest.approx(1.0, abs=1e-5)
        if "knee" in a.hinge:
            assert a.axis_model[0] > 0.95  # +x for both knees
        else:  # elbow axes mirror each other
            assert a.axis_model[0] < -0.5
        assert 0.0 <= a.rest_flexion < math.radians(60)  # rest A-pose is bent, never backwards
        upper = rest_j[0, int(anny.parents[a.joint_index])]
        bent = _child(anny, _bent(anny, axes, a.hinge, 1.2), a)[0]
        back = _child(anny, _bent(anny, axes, a.hinge, -0.5), a)[0]
        rest = rest_j[0, a.child_index]
        assert (bent - upper).norm() < (rest - upper).norm() - 0.05   # folds toward the upper limb
        if "elbow" in a.hinge:
            assert bent[1] > rest[1] + 0.1 and back[2] < rest[2]     # hand up; backwards: behind
        else:
            assert bent[2] < rest[2] - 0.1 and back[2] > rest[2]     # heel back; backwards: front


@pytest.mark.parametrize("which", ["chain", "anny"])
def test_energy_natural_low_unnatural_high(which, request):
    body = ChainBody() if which == "chain" else request.getfixturevalue("anny")
    prior = BendingPrior(body)
    rest = float(prior(torch.zeros(1, body.num_pose_joints, 3)))
    for k, hinge in enumerate(prior.hinge_names):
        r0 = prior.axes[k].rest_flexion
        nat = float(prior(_bent(body, prior.axes, hinge, 1.3)))        # bent further
        straight = float(prior(_bent(body, prior.axes, hinge, -r0)))   # straight limb
        hyper = float(prior(_bent(body, prior.axes, hinge, -r0 - 0.8)))  # 46 deg backwards
        assert nat < rest <= straight + 1e-5 < hyper
        assert hyper - straight == pytest.approx(math.exp(0.8) - 1.0, abs=1e-3)
        f = prior.flexion(_bent(body, prior.axes, hinge, 1.3))[0, k]
        assert float(f) == pytest.approx(1.3 + r0, abs=1e-4)


def test_twist_angle_extracts_the_axis_component():
    axis = torch.tensor([0.0, 0.0, 1.0])
    assert float(twist_angle(torch.tensor([0.0, 0.0, 0.7]), axis)) == pytest.approx(0.7)
    assert float(twist_angle(torch.tensor([0.9, 0.0, 0.0]), axis)) == pytest.approx(0.0, abs=1e-6)
    # 2*pi + 0.5 about the axis is the same rotation as 0.5
    assert float(twist_angle(torch.tensor([0.0, 0.0, 2 * math.pi + 0.5]), axis)) \
        == pytest.approx(0.5, abs=1e-5)


def test_finite_batched_extreme_inputs():
    body = ChainBody()
    prior = BendingPrior(body)
    g = torch.Generator().manual_seed(0)
    for scale in (10 * math.pi, 1e3, 1e6):
        pose = torch.randn(7, 23, 3, generator=g) * scale
        pose.requires_grad_(True)
        e = prior(pose)
        assert e.shape == (7,) and torch.isfinite(e).all()
        assert float(e.detach().max()) <= 4 * math.exp(math.pi) + 1e-3
        e.sum().backward()
        assert torch.isfinite(pose.grad).all()
    pose = torch.zeros(2, 23, 3)
    pose[:, 17, 1] = 10 * math.pi  # left elbow, exactly 5 full turns
    assert torch.isfinite(prior(pose)).all()


def test_gradcheck_float64():
    body = ChainBody(frames="random")
    prior = BendingPrior(body).double()
    pose = (torch.randn(2, 23, 3, dtype=torch.float64) * 0.5).requires_grad_(True)
    assert torch.autograd.gradcheck(prior, (pose,), eps=1e-6, atol=1e-5)


@pytest.mark.parametrize("kind", ["smpl", "smplx"])
def test_smpl_family_adapter_axes(kind, tmp_path):
    """The SMPL-family adapter (synthetic model files): knees about +x, elbows about -/+y."""
    body = smpl_family_body(kind, tmp_path)
    axes = {a.hinge: a for a in derive_hinge_axes(body)}
    for hinge, e in {"left_knee": (1, 0, 0), "right_knee": (1, 0, 0),
                     "left_elbow": (0, -1, 0), "right_elbow": (0, 1, 0)}.items():
        assert np.dot(axes[hinge].axis_param, e) > 0.95, (hinge, axes[hinge].axis_param)
    prior = BendingPrior(body, axes=tuple(axes.values()))
    pose = _bent(body, prior.axes, "left_knee", -1.0, batch=2)
    pose[1] = 0
    e = prior(pose)
    assert float(e[0]) > float(e[1]) + 1.0


def test_real_mocap_never_bends_backwards(anny):
    """On the CMU test split retargeted to anny, elbows and knees flex the natural way only:
    the derived axes and signs agree with real motion."""
    from smplify.errors import InputFileError
    try:
        from smplify.priors.corpus import load_corpus
        pose = torch.as_tensor(load_corpus("test"))
    except (ImportError, InputFileError) as exc:
        pytest.skip(f"no corpus: {exc}")
    flex = torch.rad2deg(BendingPrior(anny).flexion(pose))
    assert (flex < -10).float().mean() < 0.005
    assert (flex.median(0).values > 20).all()      # typically bent, naturally


@pytest.mark.parametrize("scale", [0.0, 1e-4, 0.5, 2.5])
def test_energy_node_equals_autograd_through_flexion(anny, scale):
    """The energy's hand-written backward equals autograd through :meth:`BendingPrior.flexion`,
    at and near the zero rotation too."""
    prior = BendingPrior(anny).double()
    g = torch.Generator().manual_seed(7)
    pose = (scale * torch.randn(5, anny.num_pose_joints, 3, generator=g, dtype=torch.float64)).requires_grad_(True)
    e = prior(pose)
    ref = torch.exp(-prior.sharpness * prior.flexion(pose)).sum(-1)
    (ge,) = torch.autograd.grad(e.sum(), pose)
    (gr,) = torch.autograd.grad(ref.sum(), pose)
    assert torch.allclose(e, ref, atol=1e-12)
    assert torch.allclose(ge, gr, atol=1e-10 * max(1.0, float(gr.abs().max())))
