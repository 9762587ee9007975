"""Hand-written backward passes of the body model's inner loop: tree kinematics (against
:func:`smplify.body.lbs.forward_kinematics` through autograd) and anny's shape coefficients
(against autograd through the same forward). Float64, to rounding."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import roma
import torch

from smplify.body import load_body_model
from smplify.body.anny_shape import _coefficients, shape_coefficients
from smplify.body.lbs import forward_kinematics, kinematic_levels
from smplify.body.tree_kinematics import TreePlan, rotvec_grad, tree_kinematics


@pytest.fixture(scope="module")
def model():
    return copy.deepcopy(load_body_model("anny")).double()  # not the shared float32 instance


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
    assert plan.parent.tolist() == [6, 0, 1, 0, 3, 3]      # 6: the identity past the root
    assert [a.tolist() for a in plan.ancestors] == [[6, 0, 1, 0, 3, 3], [6, 6, 0, 6, 0, 0]]
    assert plan.subtree[0].tolist() == [1.0] * 6            # the root holds everything
    assert plan.subtree[3].tolist() == [0, 0, 0, 1, 1, 1]   # bone 3 holds bones 4 and 5


def test_a_deep_chain_is_posed_like_its_running_product():
    """Pointer doubling on a 13-bone chain (4 steps, the last one partial) and a branch off it."""
    parents = [-1] + list(range(12)) + [5]
    g = torch.Generator().manual_seed(6)
    rv = torch.randn(2, 14, 3, generator=g, dtype=torch.float64)
    off = torch.randn(2, 14, 3, generator=g, dtype=torch.float64)
    G, w = tree_kinematics(rv, off, TreePlan.from_parents(parents))
    R = roma.rotvec_to_rotmat(rv)
    for b in range(2):
        Gs, ws = [R[b, 0]], [off[b, 0]]
        for c in range(1, 14):
            p = parents[c]
            Gs.append(Gs[p] @ R[b, c])
            ws.append(Gs[p] @ off[b, c] + ws[p])
        assert torch.allclose(G[b], torch.stack(Gs), atol=1e-12) and torch.allclose(w[b], torch.stack(ws), atol=1e-12)


def test_tree_kinematics_gradcheck():
    plan = TreePlan.from_parents([-1, 0, 1, 0, 3, 3, 5])
    g = torch.Generator().manual_seed(2)
    rv = torch.randn(2, 7, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    off = torch.randn(2, 7, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a, b: tree_kinematics(a, b, plan), (rv, off))


def test_tree_kinematics_equals_lbs_forward_kinematics(model):
    """On anny's 31-bone tree, with a zero and a tiny rotation among them: the values and the
    gradients of lbs' autograd forward kinematics (rest joints = the offsets' running sums)."""
    parents = np.asarray(model.parents)
    g = torch.Generator().manual_seed(3)
    B, J = 3, len(parents)
    rv = 0.7 * torch.randn(B, J, 3, generator=g, dtype=torch.float64)
    rv[0, 4], rv[1, 5] = 0.0, 1e-7
    rv.requires_grad_(True)
    joints = torch.randn(B, J, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    off = torch.cat([joints[:, :1], joints[:, 1:] - joints[:, parents[1:]]], 1)
    G, w = tree_kinematics(rv, off, TreePlan.from_parents(parents))
    w_ref, G_ref, _ = forward_kinematics(roma.rotvec_to_rotmat(rv), joints, kinematic_levels(parents))
    assert torch.allclose(G, G_ref, atol=1e-12) and torch.allclose(w, w_ref, atol=1e-12)
    wG = torch.randn(G.shape, generator=g, dtype=torch.float64)
    ww = torch.randn(w.shape, generator=g, dtype=torch.float64)
    grads = torch.autograd.grad((G * wG).sum() + (w * ww).sum(), [rv, joints])
    refs = torch.autograd.grad((G_ref * wG).sum() + (w_ref * ww).sum(), [rv, joints])
    for a, b in zip(grads, refs):
        assert torch.allclose(a, b, atol=1e-10 * max(1.0, float(b.abs().max())))


def test_shape_coefficients_backward_equals_autograd(model):
    g = torch.Generator().manual_seed(4)
    shape = torch.cat([torch.rand(6, 6, generator=g, dtype=torch.float64),
                       2 * torch.rand(6, 9, generator=g, dtype=torch.float64) - 1], 1)
    shape[0, :6] = torch.tensor([0.0, 1 / 3, 2 / 3, 1.0, 0.5, 0.25], dtype=torch.float64)  # anchors
    shape[1, :2] = torch.tensor([-0.1, 1.1], dtype=torch.float64)                          # outside
    shape[2, 6:] = 0.0
    args = (model.pheno_lo, model.pheno_step, model.pheno_n, model.pheno_gather, model.pheno_proj, 6)
    w = torch.randn(6, 153, generator=g, dtype=torch.float64)
    x = shape.clone().requires_grad_(True)
    c = shape_coefficients(x, *args)
    assert c.grad_fn is not None and type(c.grad_fn).__name__ == "_ShapeCoeffsBackward"
    (gc,) = torch.autograd.grad((c * w).sum(), x)
    x2 = shape.clone().requires_grad_(True)
    c_ref = _coefficients(x2, *args)[0]
    (g_ref,) = torch.autograd.grad((c_ref * w).sum(), x2)
    assert torch.allclose(c, c_ref, atol=1e-12) and torch.allclose(gc, g_ref, atol=1e-10)
    assert float(g_ref[:, :6].abs().sum()) > 0 and float(g_ref[:, 6:].abs().sum()) > 0
