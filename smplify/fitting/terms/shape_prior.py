"""The shape prior: the learned one (:class:`smplify.priors.shape_prior.ShapePrior`), or an L2
pull to the model's default shape where it cannot be built."""

from __future__ import annotations

from collections.abc import Callable

import torch

from smplify.fitting.objective import Term

__all__ = ["ShapePriorTerm"]


def _shape_l2(body) -> Callable:
    """L2 pull of the shape to the model's default, in units of each parameter's range."""
    lo, hi, d0 = body.shape_low.float(), body.shape_high.float(), body.shape_default.float()
    rng = torch.where(torch.isfinite(hi - lo), (hi - lo), torch.ones_like(lo)).clamp_min(1e-6)

    def energy(shape: torch.Tensor) -> torch.Tensor:
        z = (shape - d0.to(shape)) / rng.to(shape)
        return 4.0 * (z * z).sum(-1)

    return energy


class ShapePriorTerm(Term):
    """``weight * prior(shape)``, in the stages that optimise the shape."""

    name = "shape_prior"

    def __init__(self, prior: Callable | None = None):
        self.prior = prior

    def build(self, body, cfg):
        if not cfg.shape:
            return None, "off"
        try:
            from smplify.priors.shape_prior import ShapePrior

            return ShapePriorTerm(ShapePrior(body)), "ShapePrior"
        except Exception as e:  # noqa: BLE001 - the L2 pull stands in
            return ShapePriorTerm(_shape_l2(body)), f"l2 fallback ({type(e).__name__}: {e})"

    def prepare(self, stage, cfg, prob, free):
        return {} if "shape" in free else None

    def energy(self, ev, weight):
        return weight * self.prior(ev.params["shape"])
