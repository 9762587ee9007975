"""anny's shape parameters -> blendshape coefficients, as one autograd node with a hand-written backward.

The map (:meth:`smplify.body.anny_model.AnnyBody.shape_to_coeffs` documents it) is anny's
``phenotype_blendshape_weights`` and projection: each of the 6 phenotypes is interpolated
piecewise-linearly between its anchors into 5 anchor weights, each of anny's 624 macro
blendshapes takes the product of the anchor weights it mixes (one per phenotype, 1 where it mixes
none), and a fixed matrix projects those onto the 135 compact coefficients; the 9 local changes
``v`` add ``(max(v, 0), max(-v, 0))`` pairs. A fit evaluates it about a hundred times with shape
free; autograd's backward of the products and gathers is about 160 small operations, this one's
about 20 (the product's gradient uses leave-one-out products, exact when a factor is 0). The
values are checked against anny's own (``tests/body/test_anny_model.py``), the gradients against
autograd through the same forward.

Gradients follow anny: zero outside a phenotype's anchor range, one-sided from below at an anchor;
a local change at exactly 0 passes the gradient of both sides.
"""

from __future__ import annotations

import torch

__all__ = ["shape_coefficients"]


def _coefficients(shape, lo, step, n, gather, proj, n_pheno):
    """The map itself, differentiable by autograd too (the test oracle of the hand-written
    backward): ``(coefficients (B, C + 2 L), (local, inside, upper, factors))``."""
    B = shape.shape[0]
    pheno, local = shape[:, :n_pheno], shape[:, n_pheno:]
    hi = lo + step * (n - 1).to(lo.dtype)
    inside = (pheno >= lo) & (pheno <= hi)
    v = torch.where(pheno < lo, lo, pheno)
    u = (torch.where(v > hi, hi, v) - lo) / step                         # (B, 6) in [0, n-1]
    with torch.no_grad():
        upper = torch.minimum(torch.clamp(torch.ceil(u), min=1).long(), n - 1)
    alpha = u - (upper - 1).to(u.dtype)                                  # (B, 6)
    w = torch.zeros(B, n_pheno, 5, dtype=shape.dtype, device=shape.device)
    w = w.scatter(2, (upper - 1).unsqueeze(-1), (1 - alpha).unsqueeze(-1))
    w = w.scatter(2, upper.unsqueeze(-1), alpha.unsqueeze(-1))
    flat = torch.cat([w.flatten(1), torch.ones_like(w[:, :1, 0])], 1)  # (B, 31), last = 1
    factors = flat.index_select(1, gather.view(-1)).view(B, gather.shape[0], gather.shape[1])  # (B, 624, 6)
    prods = factors.prod(-1)                                             # (B, 624)
    sides = torch.stack([local.clamp_min(0), (-local).clamp_min(0)], -1).flatten(1)
    return torch.cat([prods @ proj, sides], 1), (local, inside, upper, factors)


class _ShapeCoeffs(torch.autograd.Function):
    @staticmethod
    def forward(ctx, shape, lo, step, n, gather, proj, n_pheno):
        c, (local, inside, upper, factors) = _coefficients(shape, lo, step, n, gather, proj, n_pheno)
        ctx.save_for_backward(local, inside, upper, factors, gather, proj)
        ctx.n_pheno = n_pheno
        ctx.step = step
        return c

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gc):
        local, inside, upper, factors, gather, proj = ctx.saved_tensors
        B, n_pheno = local.shape[0], ctx.n_pheno
        nc = proj.shape[1]
        g_prods = gc[:, :nc] @ proj.T                                        # (B, 624)
        ones = torch.ones_like(factors[..., :1])
        before = torch.cat([ones, factors[..., :-1]], -1).cumprod(-1)       # prod of factors < f
        after = torch.cat([ones, factors.flip(-1)[..., :-1]], -1).cumprod(-1).flip(-1)  # > f
        g_fac = (g_prods.unsqueeze(-1) * before * after).view(B, -1)        # (B, 624 * 6)
        g_flat = torch.zeros(B, n_pheno * 5 + 1, dtype=gc.dtype, device=gc.device)
        g_flat.index_add_(1, gather.view(-1), g_fac)
        g_w = g_flat[:, :-1].view(B, n_pheno, 5)
        # w[upper - 1] = 1 - alpha, w[upper] = alpha
        g_alpha = g_w.gather(2, upper.unsqueeze(-1)).squeeze(-1) - g_w.gather(2, (upper - 1).unsqueeze(-1)).squeeze(-1)
        g_pheno = g_alpha / ctx.step * inside.to(gc.dtype)
        g2 = gc[:, nc:].view(B, -1, 2)
        g_local = g2[..., 0] * (local >= 0).to(gc.dtype) - g2[..., 1] * (local <= 0).to(gc.dtype)
        return torch.cat([g_pheno, g_local], 1), None, None, None, None, None, None


def shape_coefficients(shape: torch.Tensor, lo: torch.Tensor, step: torch.Tensor, n: torch.Tensor,
                       gather: torch.Tensor, proj: torch.Tensor, n_pheno: int) -> torch.Tensor:
    """Blendshape coefficients of anny shapes (see the module doc).

    Args:
        shape: ``(B, n_pheno + L)`` phenotypes, then local changes.
        lo, step: ``(n_pheno,)`` each phenotype's first anchor and anchor spacing; n: ``(n_pheno,)``
            long, its number of anchors (2 to 5).
        gather: ``(M, n_pheno)`` long, for each macro blendshape the index of the anchor weight it
            takes from each phenotype into the flattened ``(n_pheno * 5 + 1)`` weights (the last
            entry is a constant 1).
        proj: ``(M, C)`` projection of the macro blendshapes onto the compact coefficients.

    Returns:
        ``(B, C + 2 L)`` coefficients.
    """
    return _ShapeCoeffs.apply(shape, lo, step, n, gather, proj, n_pheno)
