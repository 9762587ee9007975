"""Capsule interpenetration: geometry, radius fit, acceptance poses on anny, gradients."""

from __future__ import annotations

import math

import pytest
import torch

from chain_body import RADIUS, ChainBody, smpl_family_body
from smplify.priors.bending import BendingPrior
from smplify.priors.capsules import (CAPSULE_NAMES, CapsulePenalty, CapsuleSet, fit_capsules,
                                     penalised_pairs, point_segment_distance,
                                     segment_segment_distance)


@pytest.fixture(scope="module")
def anny():
    from smplify.body.registry import load_body_model
    return load_body_model("anny")


@pytest.fixture(scope="module")
def anny_caps(anny):
    pen = CapsulePenalty(anny)
    return pen, pen.fit(anny.shape_default[None])


def _joints(body, pose):
    p = body.zero_params(pose.shape[0])
    return body(pose, p["shape"], p["global_orient"], p["transl"]).joints


def test_segment_distance_matches_dense_sampling():
    g = torch.Generator().manual_seed(1)
    p1, q1, p2, q2 = torch.randn(4, 200, 3, generator=g, dtype=torch.float64)
    q2[:20] = p2[:20] + 0.5 * (q1[:20] - p1[:20])  # parallel segments
    d = segment_segment_distance(p1, q1, p2, q2)
    s = torch.linspace(0, 1, 401, dtype=torch.float64)
    a = p1[:, None] + s[None, :, None] * (q1 - p1)[:, None]
    b = p2[:, None] + s[None, :, None] * (q2 - p2)[:, None]
    brute = torch.cdist(a, b).flatten(1).min(-1).values
    assert torch.all(d <= brute + 1e-9)
    assert torch.allclose(d, brute, atol=5e-3)
    x = torch.randn(50, 3, dtype=torch.float64, generator=g)
    dp = point_segment_distance(x, p1[:50], q1[:50])
    assert torch.allclose(dp, torch.cdist(x[:, None], a[:50]).flatten(1).min(-1).values,
                          atol=5e-3)


def test_pair_list():
    pairs = {(CAPSULE_NAMES[i], CAPSULE_NAMES[j]) for i, j in penalised_pairs()}
    assert len(CAPSULE_NAMES) == 23 and len(pairs) == 190
    for must in [("torso2_L", "forearm1_L"), ("torso1_R", "hand_L"), ("hand_L", "thigh2_L"),
                 ("thigh2_L", "thigh2_R"), ("thigh1_L", "thigh2_R"), ("shin2_L", "foot_R"),
                 ("head", "forearm2_R"), ("upperarm_L", "upperarm_R"), ("torso2_L", "upperarm_R"),
                 ("hand_L", "hand_R")]:
        assert must in pairs or must[::-1] in pairs, must
    for allowed in [("torso2_L", "upperarm_L"), ("upperarm_L", "forearm1_L"),
                    ("forearm1_L", "forearm2_L"), ("forearm2_L", "hand_L"),
                    ("torso1_R", "thigh1_L"),
                    ("torso2_L", "head"), ("thigh2_R", "shin1_R"), ("torso1_L", "torso2_R"),
                    ("thigh1_L", "thigh1_R")]:
        assert allowed not in pairs and allowed[::-1] not in pairs, allowed


def test_fit_recovers_known_radii_and_rest_costs_nothing():
    """The synthetic tubes have known radii; bigger girth gives bigger capsules."""
    body = ChainBody()
    pen = CapsulePenalty(body)
    caps = fit_capsules(body, torch.tensor([[0.0, 0.0], [1.0, 0.0]]), penalty=pen)
    assert caps.radii.shape == (2, 23) and caps.slack.shape == (2, 190)
    r = dict(zip(CAPSULE_NAMES, caps.radii[0].tolist()))
    for cap, joint in [("forearm1_L", "elbow"), ("forearm2_L", "elbow"), ("upperarm_R", "shoulder"),
                       ("thigh2_L", "hip"), ("shin1_R", "knee")]:
        assert r[cap] == pytest.approx(RADIUS[joint], rel=0.05), cap
    assert torch.all(caps.radii[1] > caps.radii[0] * 1.3)
    j = _joints(body, torch.zeros(2, 23, 3))
    assert torch.all(pen(j, caps) == 0)


def test_anny_arm_through_torso_high_arms_free_zero(anny, anny_caps):
    """Acceptance: an arm swung across through the chest costs a lot, arms hanging free ~0."""
    pen, caps = anny_caps
    la, ra = anny.joint_index("LeftArm") - 1, anny.joint_index("RightArm") - 1
    pose = torch.zeros(4, 30, 3)
    pose[0, la] = torch.tensor([0.0, 0.0, -2.3])       # left upper arm horizontal, through chest
    pose[1, ra] = torch.tensor([0.0, 0.0, 2.0])        # right forearm/hand into the belly
    # rest A-pose (row 2) and arms hanging by the sides, elbows straightened (row 3)
    pose[3, la], pose[3, ra] = torch.tensor([0.0, 0.0, -0.5]), torch.tensor([0.0, 0.0, 0.5])
    for a in BendingPrior(anny).axes:
        if "elbow" in a.hinge:
            pose[3, a.joint_index - 1] = torch.tensor(a.axis_param) * -a.rest_flexion
    e = pen(_joints(anny, pose), caps)
    assert e.shape == (4,)
    assert float(e[0]) > 50 and float(e[1]) > 50
    assert float(e[2]) < 1e-6 and float(e[3]) < 0.5


def test_anny_radii_plausible_and_cached(anny, anny_caps):
    pen, caps = anny_caps
    r = dict(zip(CAPSULE_NAMES, caps.radii[0].tolist()))
    assert 0.07 < r["torso1_L"] < 0.16 and 0.07 < r["torso2_R"] < 0.16
    assert 0.06 < r["head"] < 0.12
    assert 0.04 < r["thigh2_L"] < r["thigh1_L"] < 0.11
    assert 0.015 < r["forearm2_R"] < r["forearm1_R"] < 0.05
    assert r["upperarm_L"] == pytest.approx(r["upperarm_R"], abs=2e-3)
    assert pen.fit(anny.shape_default[None]) is caps          # cached per exact shape
    heavy = anny.shape_default[None].clone()
    heavy[0, 3] = 1.0  # weight
    heavy = pen.fit(heavy)
    k = CAPSULE_NAMES.index("thigh1_L")
    assert heavy.radii[0, k] > caps.radii[0, k] + 0.003


def test_finite_and_batched_extreme_poses(anny, anny_caps):
    pen, caps = anny_caps
    g = torch.Generator().manual_seed(0)
    for scale in (10 * math.pi, 1e3):
        pose = (torch.randn(5, 30, 3, generator=g) * scale).requires_grad_(True)
        e = pen(_joints(anny, pose), caps)
        assert e.shape == (5,) and torch.isfinite(e).all()
        e.sum().backward()
        assert torch.isfinite(pose.grad).all()
    far = torch.full((2, 31, 3), 1e3)
    far[:, ::2] = -1e3
    assert torch.isfinite(pen(far, caps)).all()
    radii_only = pen(_joints(anny, torch.zeros(3, 30, 3)), caps.radii)  # (1, C) broadcasts
    assert radii_only.shape == (3,)


def test_gradcheck_float64():
    body = ChainBody()
    pen = CapsulePenalty(body).double()
    g = torch.Generator().manual_seed(3)
    j = _joints(body, torch.zeros(1, 23, 3)).double()
    # push the left forearm into the torso so the penalty is active
    j = j.clone()
    j[0, 20] = torch.tensor([0.05, 0.2, 0.02], dtype=torch.float64)
    j = (j + 0.01 * torch.randn(j.shape, generator=g, dtype=torch.float64)).requires_grad_(True)
    radii = torch.full((1, 23), 0.06, dtype=torch.float64, requires_grad=True)
    caps = lambda jj, rr: pen(jj, CapsuleSet(radii=rr, slack=torch.zeros(1, 190, dtype=rr.dtype)))
    assert float(caps(j, radii).detach()) > 0
    assert torch.autograd.gradcheck(caps, (j, radii), eps=1e-6, atol=1e-5)


@pytest.mark.parametrize("kind", ["smpl", "smplx"])
def test_smpl_family_adapter_capsules(kind, tmp_path):
    body = smpl_family_body(kind, tmp_path)
    pen = CapsulePenalty(body)
    caps = pen.fit(body.shape_default[None])
    assert torch.all((caps.radii > 0.005) & (caps.radii < 0.2))
    pose = torch.zeros(2, body.num_pose_joints, 3)
    pose[1, body.joint_index("left_shoulder") - 1] = torch.tensor([0.0, 0.0, -2.6])  # across chest
    e = pen(_joints(body, pose), caps)
    assert float(e[0]) == 0.0 and float(e[1]) > 10.0


def test_fixed_radii_backward_equals_autograd():
    """With fixed radii the penalty is one autograd node with a hand-written (Danskin) gradient:
    it must match autograd through the closest-point computation, and pass gradcheck."""
    body = ChainBody()
    pen = CapsulePenalty(body).double()
    g = torch.Generator().manual_seed(5)
    j = _joints(body, torch.zeros(1, 23, 3)).double().repeat(6, 1, 1)
    j[:, 20] = torch.tensor([0.05, 0.2, 0.02], dtype=torch.float64)
    j = (j + 0.03 * torch.randn(j.shape, generator=g, dtype=torch.float64)).requires_grad_(True)
    caps = CapsuleSet(radii=torch.full((1, 23), 0.06, dtype=torch.float64),
                      slack=torch.zeros(1, 190, dtype=torch.float64))
    e = pen(j, caps)
    assert e.grad_fn is not None and type(e.grad_fn).__name__ == "_PairPenaltyBackward"
    (gj,) = torch.autograd.grad(e.sum(), j)
    over = (caps.radii[:, pen.pair_a] + caps.radii[:, pen.pair_b]) - pen.pair_distance(j)
    ref = (torch.relu(over) / pen.scale).square().sum(-1)
    (gref,) = torch.autograd.grad(ref.sum(), j)
    assert float(ref.detach().min()) > 0 and torch.allclose(e, ref, atol=1e-12)
    assert torch.allclose(gj, gref, atol=1e-9 * float(gref.abs().max()))
    assert torch.autograd.gradcheck(lambda x: pen(x, caps), (j[:2].detach().requires_grad_(True),),
                                    eps=1e-6, atol=1e-5)
