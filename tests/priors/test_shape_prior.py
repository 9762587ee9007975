"""Shape prior: range barrier + population pull (anny), ||beta||^2 (SMPL family)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from chain_body import ChainBody
from smplify.priors.shape_prior import ShapePrior


@pytest.fixture(scope="module")
def anny():
    from smplify.body.registry import load_body_model
    return load_body_model("anny")


def test_anny_is_mixed_mode_zero_at_default(anny):
    """anny: 6 range phenotypes, then 9 proportions in [-1, 1] with default 0 (beta^2)."""
    prior = ShapePrior(anny)
    assert prior.mode == "mixed"
    assert bool(prior.ranged[:6].all()) and not bool(prior.ranged[6:].any())
    assert float(prior(anny.shape_default[None])) == 0.0
    s = anny.shape_default[None].clone()
    s[0, 6], s[0, 9] = 0.5, -0.3
    assert float(prior(s)) == pytest.approx(0.25 + 0.09, rel=1e-5)


def test_range_barrier_and_pull(anny):
    prior = ShapePrior(anny)
    d = anny.shape_default
    def one(k, v):
        s = d.clone()[None]
        s[0, k] = v
        return float(prior(s))
    for k in range(6):
        # inside the range: only the weak pull, at most `pull` at either end
        assert one(k, 0.7) < one(k, 0.9) < one(k, 0.98) <= prior.pull + 1e-6
        # outside: quadratic growth
        e1, e2 = one(k, 1.0 + 0.1), one(k, 1.0 + 0.2)
        assert e1 > 3 and e2 > 3 * e1
        assert one(k, -0.1) == pytest.approx(e1, rel=1e-5)
    assert one(0, 0.1) == pytest.approx(one(0, 0.9), rel=1e-5)


def test_smpl_mode_is_beta_squared():
    body = ChainBody(bounded_shape=False)
    prior = ShapePrior(body)
    assert prior.mode == "l2"
    beta = torch.tensor([[0.0, 0.0], [1.0, -2.0], [3.0, 0.5]])
    assert torch.allclose(prior(beta), (beta ** 2).sum(-1))


def test_smpl_adapter_limits_keep_beta_squared_inside():
    """SMPL-family adapters declare betas in [-5, 5] with default 0: still ||beta||^2 inside,
    a barrier beyond the limits."""
    body = SimpleNamespace(shape_low=torch.full((3,), -5.0), shape_high=torch.full((3,), 5.0),
                           shape_default=torch.zeros(3))
    prior = ShapePrior(body)
    assert prior.mode == "l2"
    beta = torch.tensor([[0.0, 1.0, -4.9], [2.0, 0.0, 0.0]])
    assert torch.allclose(prior(beta), (beta ** 2).sum(-1))
    assert float(prior(torch.tensor([[6.0, 0.0, 0.0]]))) > 36.0 + 3.0


def test_finite_batched_and_gradcheck():
    for bounded in (True, False):
        prior = ShapePrior(ChainBody(bounded_shape=bounded)).double()
        x = torch.tensor([[1e3, -1e3], [10.0, 0.5], [0.5, 0.5]], dtype=torch.float64)
        e = prior(x)
        assert e.shape == (3,) and torch.isfinite(e).all()
        if bounded:
            assert torch.isfinite(prior(torch.tensor([[1e30, -1e30]]).float())).all()
        s = torch.tensor([[0.3, 1.2], [-0.2, 0.6]], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(prior, (s,), eps=1e-6, atol=1e-5)


def test_hand_written_gradient_equals_autograd_through_the_reference(anny):
    """Inside, at and beyond the barrier band, beyond the Huber knee and outside the range, for
    anny (mixed), a bounded and an unbounded (SMPL-like) body."""
    for body in (anny, ChainBody(bounded_shape=True), ChainBody(bounded_shape=False)):
        prior = ShapePrior(body).double()
        n = prior.num_shape
        g = torch.Generator().manual_seed(0)
        x = torch.rand(6, n, generator=g, dtype=torch.float64) * 1.4 - 0.2
        x[0] = 0.01                      # inside the margin band
        x[1] = 0.5
        x[2] = 20.0                      # far beyond the Huber knee
        x[3] = -3.0
        a = x.clone().requires_grad_(True)
        b = x.clone().requires_grad_(True)
        e, e_ref = prior(a), prior.reference(b)
        w = torch.rand(6, generator=g, dtype=torch.float64)
        (ga,) = torch.autograd.grad((e * w).sum(), a)
        (gb,) = torch.autograd.grad((e_ref * w).sum(), b)
        assert torch.allclose(e, e_ref, rtol=1e-10, atol=1e-12)
        assert torch.allclose(ga, gb, rtol=1e-10, atol=1e-10)
