"""Shape prior: anny phenotypes stay in range and near the population; SMPL betas ``||beta||^2``.

One class for every body model, chosen per shape parameter from the model's declared range
(``shape_low``, ``shape_high``, ``shape_default``; :class:`smplify.body.base.BodyModel`):

- **range parameters**, a finite range whose default is not a centred zero (anny's 6
  phenotypes, each in ``[0, 1]``, 0.5 default): with ``u`` the
  value rescaled to ``[0, 1]``, a soft barrier that is zero inside ``[margin, 1 - margin]`` and
  rises quadratically outside, ``huber(excess / width)`` (linear beyond ``huber_at`` widths so it
  stays finite for any input), plus a weak quadratic pull
  ``pull * ((clamp(u, 0, 1) - u_default) / 0.5)^2`` toward the population mean (cost ``pull`` at either end of the range);
- **coefficient parameters**, default 0 and a range symmetric about 0 or none (SMPL-family
  betas, standardised by the PCA; the adapter declares ``[-5, 5]``; anny's 9 local
  changes in ``[-1, 1]``, so a MakeHuman slider at its end costs 1): the SMPLify shape prior
  ``beta^2``, plus the same barrier beyond the declared limits (no margin), so inside the range
  the energy is exactly ``||beta||^2``.

Why not anny's ``anny.shape_distribution``: it is a sampler of plausible phenotypes (uniform
gender and morphological age, Beta distributions of height/weight/muscle given age, uniform
proportions), whose weight and muscle Betas have shape parameters below 1 at most ages, i.e.
densities that go to infinity at both ends of the range. As a prior its negative log-likelihood
would push those values to 0 or 1, the opposite of what a fit needs; its height-given-age term
is sensible but needs anny's age -> years mapping to mean the same as our ``age``. The mean
``shape_default`` (0.5, anny's population-centre phenotype) is the pull target instead.
"""

from __future__ import annotations

import torch

from smplify.errors import check_shape

__all__ = ["ShapePrior"]


def _huber(x: torch.Tensor, delta: float) -> torch.Tensor:
    """``x^2`` for ``|x| <= delta``, continued linearly (C1) beyond."""
    ax = x.abs()
    return torch.where(ax <= delta, x * x, delta * (2 * ax - delta))


class _ShapePriorEnergy(torch.autograd.Function):
    """:meth:`ShapePrior.forward` as one autograd node: the fit evaluates it about a hundred times,
    and its gradient is elementwise, so the forward computes it too (tested against autograd
    through :meth:`ShapePrior.reference`) and the backward is one product."""

    @staticmethod
    def forward(ctx, shape, prior):
        c = prior._constants(shape.dtype)
        u = (shape - c["low"]) * c["inv_span"]
        below, above = c["m"] - u, u - c["one_m"]
        x = (torch.relu(below) + torch.relu(above)) * c["inv_width"]      # barrier excess, widths
        lin = x > prior.huber_at
        fin, ranged = c["finite"], c["ranged"]
        zero = torch.zeros_like(x)
        barrier = torch.where(fin, torch.where(lin, prior.huber_at * (2 * x - prior.huber_at), x * x), zero)
        dev = (u.clamp(0.0, 1.0) - c["u_default"]) * 2.0                   # (u - u0) / 0.5
        per = barrier + torch.where(ranged, prior.pull * dev * dev, shape * shape)
        # d/du of the barrier: huber'(x) / width * (+1 above the band, -1 below)
        db = torch.where(fin, torch.where(lin, 2 * prior.huber_at, 2 * x) * c["inv_width"], zero) \
            * ((above > 0).to(u.dtype) - (below > 0).to(u.dtype))
        dpull = 4.0 * prior.pull * dev * ((u >= 0) & (u <= 1)).to(u.dtype)   # clamp passes [0, 1]
        d = torch.where(ranged, db + dpull, db) * c["inv_span"] + torch.where(ranged, zero, 2.0 * shape)
        ctx.save_for_backward(d)   # dE/dshape per parameter
        return per.sum(-1)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gE):
        (d,) = ctx.saved_tensors
        return gE[:, None] * d, None


class ShapePrior(torch.nn.Module):
    """Shape prior for a :class:`~smplify.body.base.BodyModel`.

    Args:
        body: gives ``shape_low``, ``shape_high`` ``(S,)`` and ``shape_default`` ``(S,)``.
        margin: barrier-free band kept inside each end of a bounded range, fraction of the range.
        width: excess beyond the band (fraction of the range) that costs 1.
        pull: weight of the pull toward ``shape_default`` for bounded parameters.
        huber_at: the barrier grows linearly beyond this many ``width`` s.

    Call it with ``shape`` ``(B, S)`` to get ``(B,)``.
    """

    def __init__(self, body, *, margin: float = 0.02, width: float = 0.05, pull: float = 0.1,
                 huber_at: float = 100.0) -> None:
        super().__init__()
        low = torch.as_tensor(body.shape_low, dtype=torch.float32).flatten()
        high = torch.as_tensor(body.shape_high, dtype=torch.float32).flatten()
        default = torch.as_tensor(body.shape_default, dtype=torch.float32).flatten()
        finite = torch.isfinite(low) & torch.isfinite(high)
        coeff = (default == 0) & (~finite | (low == -high))
        span = torch.where(finite, high - low, torch.ones_like(low))
        self.register_buffer("ranged", finite & ~coeff)
        self.register_buffer("finite", finite)
        self.register_buffer("low", torch.where(finite, low, torch.zeros_like(low)))
        self.register_buffer("span", span)
        self.register_buffer("u_default", torch.where(finite, (default - self.low) / span,
                                                      torch.zeros_like(default)))
        self.num_shape = int(low.numel())
        self.margin, self.width, self.pull, self.huber_at = margin, width, pull, huber_at

    @property
    def mode(self) -> str:
        """``"range"`` (all range parameters), ``"l2"`` (all coefficients) or ``"mixed"``."""
        n = int(self.ranged.sum())
        return "range" if n == self.num_shape else ("l2" if n == 0 else "mixed")

    def _constants(self, dtype) -> dict:
        """The per-parameter constants of :class:`_ShapePriorEnergy` in ``dtype`` (cached)."""
        key = (dtype, self.low.device)
        cache = self.__dict__.setdefault("_const_cache", {})
        if key not in cache:
            ranged, f64 = self.ranged, torch.float64   # in float64, then rounded once
            m = torch.where(ranged, self.margin, 0.0).to(f64)
            cache[key] = {k: v.to(dtype) if v.dtype != torch.bool else v for k, v in {
                "low": self.low, "inv_span": 1.0 / self.span.to(f64), "m": m, "one_m": 1.0 - m,
                "inv_width": torch.full_like(self.low, 1.0 / self.width, dtype=f64),
                "finite": self.finite, "u_default": self.u_default, "ranged": ranged}.items()}
        return cache[key]

    def _apply(self, fn, recurse=True):
        self.__dict__.pop("_const_cache", None)  # .double(), .to(): rebuild the constants
        return super()._apply(fn, recurse)

    def forward(self, shape: torch.Tensor) -> torch.Tensor:
        """Energy ``(B,)`` of shape parameters ``(B, S)``."""
        check_shape("shape", tuple(shape.shape), (None, self.num_shape))
        return _ShapePriorEnergy.apply(shape, self)

    def reference(self, shape: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` written for autograd (the test oracle of its hand-written gradient)."""
        check_shape("shape", tuple(shape.shape), (None, self.num_shape))
        dt = shape.dtype
        ranged = self.ranged
        u = (shape - self.low.to(dt)) / self.span.to(dt)
        m = torch.where(ranged, self.margin, 0.0).to(dt)
        excess = torch.relu(m - u) + torch.relu(u - (1.0 - m))
        barrier = torch.where(self.finite, _huber(excess / self.width, self.huber_at), 0.0)
        pull = self.pull * ((u.clamp(0.0, 1.0) - self.u_default.to(dt)) / 0.5).square()
        per = barrier + torch.where(ranged, pull, shape.square())
        return per.sum(-1)
