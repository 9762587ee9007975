"""Batched L-BFGS with a per-problem line search and per-problem convergence.

``torch.optim.LBFGS`` treats a batch of independent problems as one problem: one step length,
one curvature history (its inner products mix problems) and one stopping test, so a batch
converges worse than the same problems one by one. Here every problem ``u`` of a ``(U, n)``
variable has its own history, its own backtracking (Armijo) step and its own stopping test;
a problem that has converged is frozen and, once enough have, the batch is compacted so that
the remaining evaluations only compute the active problems.

The energy function is called as ``fn(x, idx) -> (f, g)`` with ``x`` ``(A, n)`` the variables of
the problems ``idx`` (``(A,)`` long indices into the full batch), and returns their energies
``(A,)`` and gradients ``(A, n)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch

__all__ = ["lbfgs_batched", "LbfgsStats", "energy_and_grad"]


@dataclasses.dataclass
class LbfgsStats:
    """Counters of one :func:`lbfgs_batched` run.

    Attributes:
        iterations: ``(U,)`` iterations per problem.
        evaluations: calls of ``fn`` (each evaluates the active subset).
        problem_evaluations: sum over calls of the number of problems evaluated.
        converged: ``(U,)`` bool, stopped by a tolerance (False: hit ``max_iters``).
    """

    iterations: torch.Tensor
    evaluations: int = 0
    problem_evaluations: int = 0
    converged: torch.Tensor | None = None


def energy_and_grad(energy: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]):
    """Wrap ``energy(x, idx) -> (A,)`` into ``fn(x, idx) -> (f, g)`` by autograd."""

    def fn(x: torch.Tensor, idx: torch.Tensor):
        with torch.enable_grad():
            x = x.detach().requires_grad_(True)
            f = energy(x, idx)
            (g,) = torch.autograd.grad(f.sum(), x)
        return f.detach(), g.detach()

    return fn


def _compact_direction(g, S, Y, rho, gamma):
    """``-H g`` for each problem by L-BFGS's compact representation (Byrd, Nocedal & Schnabel,
    "Representations of quasi-Newton matrices and their use in limited memory methods", 1994,
    eq. 3.13): ``H = gamma I + [S gamma Y] M [S gamma Y]^T`` with the ``2m x 2m`` middle matrix
    applied through two triangular solves with ``R = triu(S^T Y)``. The same direction as the
    two-loop recursion (tested against it) in about 20 tensor operations instead of about 10 per
    history slot. ``g`` ``(A, n)``, history ``S, Y`` ``(A, m, n)`` newest last, ``rho`` ``(A, m)``
    (0 marks an empty slot: unfilled, a rejected curvature pair or a reset), ``gamma`` ``(A,)``
    initial scaling; empty slots are zeroed out and get an identity row in ``R``, which decouples
    them."""
    m = (rho != 0).to(g.dtype)                                   # (A, m)
    Sm, Ym = S * m[..., None], Y * m[..., None]                  # (A, m, n)
    SY = Sm @ Ym.transpose(1, 2)                                 # SY[i, j] = s_i . y_j
    R = torch.triu(SY) + torch.diag_embed(1.0 - m)
    gam = gamma[:, None, None]
    gc = g.unsqueeze(-1)                                         # (A, n, 1)
    p2 = -torch.linalg.solve_triangular(R, Sm @ gc, upper=True)  # -R^-1 S^T g
    rhs = -(torch.diagonal(SY, dim1=1, dim2=2).unsqueeze(-1) * p2 + gam * (Ym @ (Ym.transpose(1, 2) @ p2))) \
        - gam * (Ym @ gc)
    p1 = torch.linalg.solve_triangular(R.transpose(1, 2), rhs, upper=False)
    Hg = gamma[:, None] * g + (Sm.transpose(1, 2) @ p1 + gam * (Ym.transpose(1, 2) @ p2)).squeeze(-1)
    return -Hg


def lbfgs_batched(
    fn: Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]],
    x0: torch.Tensor,
    *,
    max_iters: int = 50,
    history: int = 10,
    ftol: float = 1e-5,
    gtol: float = 1e-5,
    max_linesearch: int = 8,
    max_step: float = 0.2,
    c1: float = 1e-4,
    compact_below: float = 0.75,
    min_iters: int = 3,
    ftol_iters: int = 2,
) -> tuple[torch.Tensor, torch.Tensor, LbfgsStats]:
    """Minimise ``U`` independent problems at once.

    Args:
        fn: ``fn(x (A, n), idx (A,)) -> (f (A,), g (A, n))``, see the module docstring.
        x0: ``(U, n)`` starting points.
        max_iters: iterations per problem at most.
        history: L-BFGS memory.
        ftol: relative energy decrease below which a problem has converged.
        gtol: largest absolute gradient entry below which a problem has converged.
        max_linesearch: backtracking trials per iteration; a problem whose line search fails
            twice in a row (after a reset to steepest descent) stops.
        max_step: largest entry of the first (steepest-descent) step.
        c1: Armijo constant.
        compact_below: evaluate only the active problems once fewer than this fraction are active.
        min_iters: iterations a problem makes before ``ftol`` can stop it.
        ftol_iters: consecutive iterations below ``ftol`` that stop a problem.
    Returns:
        ``(x (U, n), f (U,), stats)``.
    """
    U, n = x0.shape
    dev, dt = x0.device, x0.dtype
    x = x0.detach().clone()
    all_idx = torch.arange(U, device=dev)
    f, g = fn(x, all_idx)
    stats = LbfgsStats(iterations=torch.zeros(U, dtype=torch.long), evaluations=1, problem_evaluations=U)
    S = torch.zeros(U, history, n, dtype=dt, device=dev)
    Y = torch.zeros_like(S)
    rho = torch.zeros(U, history, dtype=dt, device=dev)
    gamma = torch.ones(U, dtype=dt, device=dev)
    active = torch.isfinite(f) & (g.abs().amax(-1) > gtol)
    converged = ~active.clone()
    fails = torch.zeros(U, dtype=torch.long, device=dev)
    n_small = torch.zeros(U, dtype=torch.long, device=dev)  # consecutive small decreases
    first = torch.ones(U, dtype=torch.bool, device=dev)

    for _ in range(max_iters):
        if not bool(active.any()):
            break
        # choose which problems to evaluate: all (no copies: views of the state) or only the
        # active ones (gathered); the fast paths below skip indexing that would select everything
        full = float(active.float().mean()) >= compact_below
        idx = all_idx if full else all_idx[active]
        take = (lambda T: T) if full else (lambda T: T[idx])  # noqa: E731
        act = take(active)
        xi, fi, gi = take(x), take(f), take(g)
        d = _compact_direction(gi, take(S), take(Y), take(rho), take(gamma))
        fst = take(first)
        if bool(fst.any()):
            sd = -gi[fst]
            scale = (max_step / sd.abs().amax(-1).clamp_min(1e-12)).clamp(max=1.0)
            d[fst] = sd * scale[:, None]
        gd = (gi * d).sum(-1)
        bad = ~(gd < 0) | ~torch.isfinite(gd)
        if bool(bad.any()):  # not a descent direction: restart from steepest descent
            sd = -gi[bad]
            scale = (max_step / sd.abs().amax(-1).clamp_min(1e-12)).clamp(max=1.0)
            d[bad] = sd * scale[:, None]
            gd[bad] = (gi[bad] * d[bad]).sum(-1)
            rho[idx[bad]] = 0.0
        t = torch.ones(len(idx), dtype=dt, device=dev)
        pending = act.clone()
        f_new, g_new = fi.clone(), gi.clone()
        for _ls in range(max_linesearch):
            if not bool(pending.any()):
                break
            if bool(pending.all()):  # every problem still searching (the first trial, mostly)
                ft, gt = fn(xi + t[:, None] * d, idx)
                stats.evaluations += 1
                stats.problem_evaluations += len(idx)
                ok = torch.isfinite(ft) & (ft <= fi + c1 * t * gd)
                f_new, g_new = torch.where(ok, ft, f_new), torch.where(ok[:, None], gt, g_new)
                pending = ~ok
                if bool(ok.all()):
                    break
                sub = pending.nonzero().squeeze(1)
                ftr = ft[sub]
            else:
                sub = pending.nonzero().squeeze(1)
                xt = xi[sub] + t[sub, None] * d[sub]
                ft, gt = fn(xt, idx[sub])
                stats.evaluations += 1
                stats.problem_evaluations += len(sub)
                ok = torch.isfinite(ft) & (ft <= fi[sub] + c1 * t[sub] * gd[sub])
                acc = sub[ok]
                f_new[acc], g_new[acc] = ft[ok], gt[ok]
                pending[acc] = False
                sub, ftr = sub[~ok], ft[~ok]
            # quadratic interpolation of the step, kept within [0.1, 0.5] of the last one
            if len(sub):
                tt = t[sub]
                denom = 2.0 * (ftr - fi[sub] - gd[sub] * tt)
                tq = torch.where(torch.isfinite(ftr) & (denom > 0), -gd[sub] * tt * tt / denom, 0.5 * tt)
                t[sub] = torch.minimum(torch.maximum(tq, 0.1 * tt), 0.5 * tt)
        moved = act & ~pending
        failed = act & pending
        allm = full and bool(moved.all())  # every problem took a step: whole-tensor updates
        gidx = all_idx if allm else idx[moved]
        if len(gidx):
            mv = (lambda T: T) if allm else (lambda T: T[moved])  # noqa: E731
            s = mv(t)[:, None] * mv(d)
            y = mv(g_new) - mv(gi)
            sy = (s * y).sum(-1)
            yy = (y * y).sum(-1).clamp_min(1e-30)
            good = sy > 1e-10 * yy
            new_rho = torch.where(good, 1.0 / sy.clamp_min(1e-30), torch.zeros_like(sy))
            # shift the history of every moved problem; problems whose pair fails the curvature
            # condition get an empty slot (rho = 0), which the search direction skips.
            df = f[gidx] - mv(f_new)
            if allm:
                S, Y, rho = (torch.roll(T, -1, dims=1) for T in (S, Y, rho))
                S[:, -1], Y[:, -1], rho[:, -1] = s, y, new_rho
                gamma = torch.where(good, sy / yy, gamma)
                first.fill_(False)
                x = xi + s
                f, g = f_new, g_new
                fails.zero_()
                stats.iterations += 1
            else:
                S[gidx] = torch.roll(S[gidx], -1, dims=1)
                Y[gidx] = torch.roll(Y[gidx], -1, dims=1)
                rho[gidx] = torch.roll(rho[gidx], -1, dims=1)
                S[gidx, -1] = s
                Y[gidx, -1] = y
                rho[gidx, -1] = new_rho
                gamma[gidx] = torch.where(good, sy / yy, gamma[gidx])
                first[gidx] = False
                x[gidx] = xi[moved] + s
                f[gidx] = f_new[moved]
                g[gidx] = g_new[moved]
                stats.iterations[gidx.cpu()] += 1
                fails[gidx] = 0
            # small decreases stop a problem only after min_iters steps (the first ones, steepest
            # descent and then a quasi-Newton step from one curvature pair, are often tiny, badly
            # scaled steps far from a minimum) and ftol_iters in a row (one badly scaled step far
            # from the minimum is not convergence)
            small = df < ftol * f[gidx].abs().clamp_min(1.0)
            run = torch.where(small, n_small[gidx] + 1, torch.zeros_like(n_small[gidx]))
            n_small[gidx] = run
            stop = (run >= ftol_iters) & (stats.iterations[gidx.cpu()].to(dev) >= min_iters)
            done = stop | (g[gidx].abs().amax(-1) < gtol)
            converged[gidx[done]] = True
            active[gidx[done]] = False
        fidx = idx[failed]
        if len(fidx):
            # a failed line search: reset to steepest descent once, then give up
            fails[fidx] += 1
            rho[fidx] = 0.0
            first[fidx] = True
            stop = fidx[fails[fidx] >= 2]
            converged[stop] = True
            active[stop] = False
    stats.converged = converged
    return x, f, stats
