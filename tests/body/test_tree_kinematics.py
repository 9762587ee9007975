"""Hand-written backward passes of the body model's inner loop: tree kinematics, rotations, anny's
shape coefficients. Each must give autograd's values and gradients (float64, to rounding)."""

from __future__ import annotations

import copy

import pytest
import roma
import torch

import smplify.body.anny_model as anny_model
from smplify.body import load_body_model
from smplify.body.tree_kinematics import TreePlan, rodrigues, rotvec_grad, tree_kinematics


@pytest.fixture(scope="module")
def model():
    return copy.deepcopy(load_body_model("anny")).double()  # not the shared float32 instance


@pytest.fixture
def reference_path():
    """Switch the anny model to plain autograd (its loop and gathers) for the duration."""
    anny_model.FAST_KINEMATICS = False
    yield
    anny_model.FAST_KINEMATICS = True


@pytest.mark.parametrize("scale", [0.0, 1e-5, 1e-3, 0.3, 2.0, 6.0])
def test_rodrigues_matches_roma(scale):
    v = torch.randn(500, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * scale
    assert torch.allclose(rodrigues(v), roma.rotvec_to_rotmat(v), atol=1e-12)


@pytest.mark.parametrize("scale", [0.0, 1e-4, 0.5, 3.0])
def test_rotvec_grad_is_the_chain_rule_through_roma(scale):
    g = torch.Generator().manual_seed(1)
    v = (torch.randn(64, 3, generator=g, dtype=torch.float64) * scale).requires_grad_(True)
    gR = torch.randn(64, 3, 3, generator=g, dtype=torch.float64)
    R = roma.rotvec_to_rotmat(v)
    (ref,) = torch.autograd.grad((R * gR).sum(), v)
    assert torch.allclose(rotvec_grad(v.detach(), R.detach(), gR), ref, atol=1e-10)


def test_tree_plan_of_a_small_tree():
    plan = TreePlan.from_parents([-1, 0, 1, 0, 3, 3])
    assert plan.order.tolist() == [0, 1, 3, 2, 4, 5] and plan.levels == ((0, 1), (1, 3), (3, 6))
    assert plan.parent.tolist() == [0, 0, 1, 2, 2]         # depth positions of the parents
    assert plan.subtree[0].tolist() == [1.0] * 6            # the root holds everything
    assert plan.subtree[2].tolist() == [0, 0, 1, 0, 1, 1]   # bone 3 holds bones 4 and 5


def test_tree_kinematics_gradcheck():
    plan = TreePlan.from_parents([-1, 0, 1, 0, 3, 3, 5])
    g = torch.Generator().manual_seed(2)
    rv = torch.randn(2, 7, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    off = torch.randn(2, 7, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a, b: tree_kinematics(a, b, plan), (rv, off))


def _values_and_grads(model, seed):
    g = torch.Generator().manual_seed(seed)
    B = 4
    p = {"pose": 0.6 * torch.randn(B, 30, 3, generator=g, dtype=torch.float64),
         "shape": torch.cat([torch.rand(B, 6, generator=g, dtype=torch.float64),
                             2 * torch.rand(B, 9, generator=g, dtype=torch.float64) - 1], 1),
         "global_orient": torch.randn(B, 3, generator=g, dtype=torch.float64),
         "transl": torch.randn(B, 3, generator=g, dtype=torch.float64)}
    # edge cases: a zero rotation, a tiny one, phenotypes on an anchor and out of range, local at 0
    p["pose"][0, 3] = 0.0
    p["pose"][1, 4] = 1e-6
    p["shape"][2, :3] = torch.tensor([0.0, 1 / 3, 1.0])
    p["shape"][3, 4] = 1.2
    p["shape"][3, 7] = 0.0
    for v in p.values():
        v.requires_grad_(True)
    out = model(**p, layout="coco17_feet")
    wk = torch.randn(out.keypoints.shape, generator=g, dtype=torch.float64)
    wj = torch.randn(out.joints.shape, generator=g, dtype=torch.float64)
    loss = (out.keypoints * wk).sum() + (out.joints * wj).sum()
    grads = torch.autograd.grad(loss, list(p.values()))
    return out.keypoints.detach(), out.joints.detach(), grads


def test_fast_body_equals_autograd_through_the_loop(model):
    fast = _values_and_grads(model, 3)
    anny_model.FAST_KINEMATICS = False
    try:
        ref = _values_and_grads(model, 3)
    finally:
        anny_model.FAST_KINEMATICS = True
    assert torch.allclose(fast[0], ref[0], atol=1e-12) and torch.allclose(fast[1], ref[1], atol=1e-12)
    for a, b in zip(fast[2], ref[2]):
        assert torch.allclose(a, b, atol=1e-10 * max(1.0, float(b.abs().max())))


def test_shape_coefficients_equal_the_gather_form(model, reference_path):
    g = torch.Generator().manual_seed(4)
    shape = torch.cat([torch.rand(6, 6, generator=g, dtype=torch.float64),
                       2 * torch.rand(6, 9, generator=g, dtype=torch.float64) - 1], 1)
    shape[0, :6] = torch.tensor([0.0, 1 / 3, 2 / 3, 1.0, 0.5, 0.25], dtype=torch.float64)  # anchors
    shape[1, :2] = torch.tensor([-0.1, 1.1], dtype=torch.float64)                          # outside
    shape[2, 6:] = 0.0
    w = torch.randn(6, 153, generator=g, dtype=torch.float64)
    results = []
    for fast in (False, True):
        anny_model.FAST_KINEMATICS = fast
        x = shape.clone().requires_grad_(True)
        c = model.shape_to_coeffs(x)
        results.append((c.detach(), torch.autograd.grad((c * w).sum(), x)[0]))
    assert torch.allclose(results[0][0], results[1][0], atol=1e-12)
    assert torch.allclose(results[0][1], results[1][1], atol=1e-10)
