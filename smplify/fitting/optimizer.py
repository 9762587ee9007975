"""Batched L-BFGS with a per-problem line search and per-problem convergence.

``torch.optim.LBFGS`` treats a batch of independent problems as one problem: one step length,
one curvature history (its inner products mix problems) and one stopping test, so a batch
converges worse than the same problems one by one. Here every problem ``u`` of a ``(U, n)``
variable has its own history, its own backtracking (Armijo) step and its own stopping test;
a problem that has converged is frozen and, once enough have, the batch is compacted so that
the remaining evaluations only compute the active problems. The line searches are not in step:
each call evaluates every active problem's current trial, a first step or a backtracking one.

The energy function is called as ``fn(x, idx) -> (f, g)`` with ``x`` ``(A, n)`` the variables of
the problems ``idx`` (``(A,)`` long indices into the full batch), and returns their energies
``(A,)`` and gradients ``(A, n)``, or a callable that computes those gradients when asked
(:func:`energy_and_grad`'s backward pass): a call whose trial points all fail the line search
never runs it.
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
    """Wrap ``energy(x, idx) -> (A,)`` into ``fn(x, idx) -> (f, g)`` by autograd, ``g`` lazily: a
    callable that runs the backward pass (once) and returns the ``(A, n)`` gradients."""

    def fn(x: torch.Tensor, idx: torch.Tensor):
        with torch.enable_grad():
            x = x.detach().requires_grad_(True)
            f = energy(x, idx)

        def grad() -> torch.Tensor:
            (g,) = torch.autograd.grad(f.sum(), x)
            return g.detach()

        return f.detach(), grad

    return fn


def _grad(g) -> torch.Tensor:
    """``fn``'s gradients, computing them if ``fn`` returned them lazily."""
    return g() if callable(g) else g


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


def _steepest(g: torch.Tensor, max_step: float) -> torch.Tensor:
    """Steepest descent ``-g`` ``(A, n)`` scaled so that no entry exceeds ``max_step``."""
    scale = (max_step / g.abs().amax(-1).clamp_min(1e-12)).clamp(max=1.0)
    return -g * scale[:, None]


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

    Each call of ``fn`` evaluates one trial point of every active problem, whatever stage of its
    own line search it is at: a problem whose trial fails the Armijo test retries a shorter step
    in the next call while the others go on with their next iterations. So a backtracking problem
    costs the batch no call of its own, and a stage takes about as many calls as its slowest
    problem takes trials (not the sum over iterations of the most trials any problem needed).
    Every problem follows exactly the trajectory it would follow alone.

    Args:
        fn: ``fn(x (A, n), idx (A,)) -> (f (A,), g (A, n))``, see the module docstring.
        x0: ``(U, n)`` starting points.
        max_iters: line searches per problem at most (an iteration is one line search, accepted
            or failed).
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
    g = _grad(g)
    stats = LbfgsStats(iterations=torch.zeros(U, dtype=torch.long), evaluations=1, problem_evaluations=U)
    S = torch.zeros(U, history, n, dtype=dt, device=dev)
    Y = torch.zeros_like(S)
    rho = torch.zeros(U, history, dtype=dt, device=dev)
    gamma = torch.ones(U, dtype=dt, device=dev)
    active = torch.isfinite(f) & (g.abs().amax(-1) > gtol)
    converged = ~active.clone()
    if max_iters <= 0:
        active[:] = False
    fails = torch.zeros(U, dtype=torch.long, device=dev)
    n_small = torch.zeros(U, dtype=torch.long, device=dev)  # consecutive small decreases
    first = torch.ones(U, dtype=torch.bool, device=dev)
    searches = torch.zeros(U, dtype=torch.long, device=dev)  # line searches ended (accepted or failed)
    d = torch.zeros(U, n, dtype=dt, device=dev)              # each problem's search direction,
    gd = torch.zeros(U, dtype=dt, device=dev)                # its slope g . d,
    t = torch.zeros(U, dtype=dt, device=dev)                 # its trial step (0 once inactive)
    trials = torch.zeros(U, dtype=torch.long, device=dev)    # and the trials of its line search

    ALL = slice(None)  # as an index: every problem, as views (no gather, no scatter)

    def start_search(ids) -> None:
        """New line searches of problems ``ids`` (a long tensor, or ``ALL``): L-BFGS directions,
        steepest descent (scaled to ``max_step``) for a first iteration or wherever the direction
        is not a descent one."""
        gi = g[ids]
        di = _compact_direction(gi, S[ids], Y[ids], rho[ids], gamma[ids])
        fst = first[ids]
        if bool(fst.any()):
            di[fst] = _steepest(gi[fst], max_step)
        gdi = (gi * di).sum(-1)
        bad = ~(gdi < 0) | ~torch.isfinite(gdi)
        if bool(bad.any()):  # not a descent direction: restart from steepest descent
            di[bad] = _steepest(gi[bad], max_step)
            gdi[bad] = (gi[bad] * di[bad]).sum(-1)
            rho[(all_idx if ids is ALL else ids)[bad]] = 0.0
        nonlocal d, gd
        if ids is ALL:
            d, gd = di, gdi
        else:
            d[ids], gd[ids] = di, gdi
        t[ids] = 1.0
        trials[ids] = 0

    def stop(ids: torch.Tensor, conv: torch.Tensor | None) -> None:
        if conv is not None:
            converged[ids[conv]] = True
            ids = ids[conv]
        active[ids] = False
        t[ids] = 0.0  # an inactive problem evaluated along with the rest stays where it is

    start_search(ALL if bool(active.all()) else all_idx[active])
    while bool(active.any()):
        # evaluate every problem (no gather) while most are active, else only the active ones
        whole = float(active.float().mean()) >= compact_below
        idx = all_idx if whole else all_idx[active]
        ri = ALL if whole else idx
        ti = t[ri]
        ft, gt = fn(x[ri] + ti[:, None] * d[ri], idx)
        stats.evaluations += 1
        stats.problem_evaluations += len(idx)
        act = active[ri]
        ok = act & torch.isfinite(ft) & (ft <= f[ri] + c1 * ti * gd[ri])
        ended = []
        if bool(ok.any()):
            every = whole and bool(ok.all())   # every problem moved: whole-tensor updates
            acc, ra = (all_idx, ALL) if every else (idx[ok], idx[ok])
            gt = _grad(gt)                     # gradients only of calls that move a problem
            f_new, g_new = (ft, gt) if every else (ft[ok], gt[ok])
            s = t[ra, None] * d[ra]
            y = g_new - g[ra]
            sy = (s * y).sum(-1)
            yy = (y * y).sum(-1).clamp_min(1e-30)
            good = sy > 1e-10 * yy
            # shift the history; pairs that fail the curvature condition get an empty slot
            # (rho = 0), which the search direction skips
            new_rho = torch.where(good, 1.0 / sy.clamp_min(1e-30), torch.zeros_like(sy))
            df = f[ra] - f_new
            if every:
                S = torch.cat([S[:, 1:], s.unsqueeze(1)], 1)
                Y = torch.cat([Y[:, 1:], y.unsqueeze(1)], 1)
                rho = torch.cat([rho[:, 1:], new_rho.unsqueeze(1)], 1)
                gamma = torch.where(good, sy / yy, gamma)
                x, f, g = x + s, f_new, g_new
            else:
                S[ra] = torch.cat([S[ra, 1:], s.unsqueeze(1)], 1)
                Y[ra] = torch.cat([Y[ra, 1:], y.unsqueeze(1)], 1)
                rho[ra] = torch.cat([rho[ra, 1:], new_rho.unsqueeze(1)], 1)
                gamma[ra] = torch.where(good, sy / yy, gamma[ra])
                x[ra] += s
                f[ra], g[ra] = f_new, g_new
            first[ra] = False
            fails[ra] = 0
            searches[ra] += 1
            its = stats.iterations
            its[ra if every else acc.cpu()] += 1
            # small decreases stop a problem only after min_iters steps (the first ones, steepest
            # descent and then a quasi-Newton step from one curvature pair, are often tiny, badly
            # scaled steps far from a minimum) and ftol_iters in a row (one badly scaled step far
            # from the minimum is not convergence)
            small = df < ftol * f_new.abs().clamp_min(1.0)
            run = torch.where(small, n_small[ra] + 1, torch.zeros_like(n_small[ra]))
            n_small[ra] = run
            done = ((run >= ftol_iters) & (its[ra if every else acc.cpu()].to(dev) >= min_iters)) \
                | (g_new.abs().amax(-1) < gtol)
            if bool(done.any()):
                stop(acc, done)
            ended.append(acc)
        rej = act & ~ok
        if bool(rej.any()):
            rj = idx[rej]
            trials[rj] += 1
            out = trials[rj] >= max_linesearch
            more = rj[~out]
            if len(more):
                # quadratic interpolation of the step, kept within [0.1, 0.5] of the last one
                ftr, tt = ft[rej][~out], t[more]
                denom = 2.0 * (ftr - f[more] - gd[more] * tt)
                tq = torch.where(torch.isfinite(ftr) & (denom > 0), -gd[more] * tt * tt / denom, 0.5 * tt)
                t[more] = torch.minimum(torch.maximum(tq, 0.1 * tt), 0.5 * tt)
            failed = rj[out]
            if len(failed):
                # a failed line search: reset to steepest descent once, then give up
                fails[failed] += 1
                rho[failed] = 0.0
                first[failed] = True
                searches[failed] += 1
                stop(failed, fails[failed] >= 2)
                ended.append(failed)
        if ended:
            e = ended[0] if len(ended) == 1 else torch.cat(ended)
            out_of_iters = searches[e] >= max_iters
            if bool(out_of_iters.any()):
                stop(e[out_of_iters], None)  # out of iterations: not converged
            if len(e) == U and bool(active.all()):
                start_search(ALL)
            else:
                e = e[active[e]]
                if len(e):
                    start_search(e)
    stats.converged = converged
    return x, f, stats
