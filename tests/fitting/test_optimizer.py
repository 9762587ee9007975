"""The batched L-BFGS: per-problem convergence, compaction, agreement with one-by-one solves."""

import torch

from smplify.fitting.optimizer import energy_and_grad, lbfgs_batched


def _rosen(a):
    def energy(x, idx):
        aa = a[idx]
        return (aa - x[:, 0]) ** 2 + 100 * (x[:, 1] - x[:, 0] ** 2) ** 2 + ((x[:, 2:] - aa[:, None]) ** 2).sum(-1)
    return energy


def test_batch_converges_each_problem_to_its_own_minimum():
    torch.manual_seed(0)
    a = torch.rand(6, dtype=torch.float64) * 2 + 0.5
    x0 = torch.randn(6, 4, dtype=torch.float64)
    x, f, st = lbfgs_batched(energy_and_grad(_rosen(a)), x0, max_iters=300, ftol=1e-14, gtol=1e-8)
    assert torch.allclose(x[:, 0], a, atol=1e-4)
    assert torch.allclose(x[:, 2:], a[:, None].expand(-1, 2), atol=1e-4)
    assert bool(st.converged.all())
    # problems stop at different iterations (per-problem convergence) ...
    assert len(set(st.iterations.tolist())) > 1
    # ... and the evaluated problem count is below "all problems every call" (compaction)
    assert st.problem_evaluations < st.evaluations * 6


def test_batched_equals_single():
    torch.manual_seed(1)
    a = torch.rand(3, dtype=torch.float64) + 0.5
    x0 = torch.randn(3, 3, dtype=torch.float64)
    xb, fb, _ = lbfgs_batched(energy_and_grad(_rosen(a)), x0, max_iters=200, ftol=1e-14, gtol=1e-9)
    for i in range(3):
        e = _rosen(a[i:i + 1])
        xs, fs, _ = lbfgs_batched(energy_and_grad(lambda x, idx: e(x, idx * 0)), x0[i:i + 1], max_iters=200,
                                  ftol=1e-14, gtol=1e-9)
        assert torch.allclose(xs[0], xb[i], atol=1e-5)


def test_non_finite_start_is_left_alone():
    def energy(x, idx):
        return (x * x).sum(-1) + torch.where(idx == 1, torch.tensor(float("nan"), dtype=x.dtype), torch.zeros_like(x[:, 0]))
    x0 = torch.ones(3, 2)
    x, f, st = lbfgs_batched(energy_and_grad(energy), x0, max_iters=50)
    assert torch.allclose(x[0], torch.zeros(2), atol=1e-3) and torch.allclose(x[2], torch.zeros(2), atol=1e-3)
    assert torch.equal(x[1], x0[1])


def test_a_tiny_first_step_does_not_stop_a_problem():
    """A badly scaled problem whose steepest-descent first step barely lowers the energy: ftol
    stops it only after ``min_iters`` iterations, by which time L-BFGS has its curvature."""
    w = torch.tensor([1e4, 1e-2])

    def fn(x, idx):
        return 0.5 * (w * x * x).sum(-1), w * x

    x0 = torch.tensor([[0.003, 100.0]])
    _, f_early, st_early = lbfgs_batched(fn, x0, max_iters=30, ftol=1e-3, min_iters=0, ftol_iters=1)
    assert f_early.item() > 40 and st_early.iterations.item() == 1  # stopped after one tiny step
    _, f, st = lbfgs_batched(fn, x0, max_iters=30, ftol=1e-3)
    assert f.item() < 1e-6 and bool(st.converged.all())


def test_one_small_decrease_later_on_does_not_stop_a_problem():
    """Past the first steps, one iteration that barely lowers the energy (a badly scaled
    quasi-Newton step in Rosenbrock's valley) is not convergence: ftol stops a problem only after
    ``ftol_iters`` such iterations in a row."""
    def rosen(x, idx):
        return (1 - x[:, 0]) ** 2 + 100 * (x[:, 1] - x[:, 0] ** 2) ** 2

    torch.manual_seed(0)
    x0 = (torch.randn(12, 2, dtype=torch.float64) * 1.5)[1:2]
    _, f_one, st_one = lbfgs_batched(energy_and_grad(rosen), x0, max_iters=200, ftol=1e-3, ftol_iters=1)
    assert f_one.item() > 1.0 and st_one.iterations.item() < 10     # stopped far from the minimum
    _, f, st = lbfgs_batched(energy_and_grad(rosen), x0, max_iters=200, ftol=1e-3)
    assert f.item() < 1e-3


def _two_loop(g, S, Y, rho, gamma):
    """L-BFGS's two-loop recursion (Nocedal & Wright, algorithm 7.4): ``-H g`` per problem,
    skipping empty slots (``rho = 0``); the reference for the optimiser's compact form."""
    q = g.clone()
    alpha = {}
    for i in reversed(range(S.shape[1])):
        alpha[i] = rho[:, i] * (S[:, i] * q).sum(-1)
        q = q - alpha[i][:, None] * Y[:, i]
    r = gamma[:, None] * q
    for i in range(S.shape[1]):
        b = rho[:, i] * (Y[:, i] * r).sum(-1)
        r = r + S[:, i] * (alpha[i] - b)[:, None]
    return -r


def test_compact_direction_equals_the_two_loop_recursion():
    """The compact-representation direction is the two-loop recursion's, with empty history slots
    (rho = 0: unfilled, rejected curvature pairs, resets) anywhere in the history."""
    from smplify.fitting.optimizer import _compact_direction

    g = torch.Generator().manual_seed(3)
    A, m, n = 5, 10, 30
    H = torch.randn(A, n, n, generator=g, dtype=torch.float64)
    H = H @ H.transpose(1, 2) + torch.eye(n, dtype=torch.float64)
    S = torch.randn(A, m, n, generator=g, dtype=torch.float64)
    Y = (H @ S.transpose(1, 2)).transpose(1, 2)   # curvature pairs of a convex quadratic
    rho = 1.0 / (S * Y).sum(-1)
    rho[1, :4] = 0.0
    rho[2, 5] = 0.0
    rho[3] = 0.0
    gamma = torch.rand(A, generator=g, dtype=torch.float64) + 0.1
    grad = torch.randn(A, n, generator=g, dtype=torch.float64)
    ref = _two_loop(grad, S, Y, rho, gamma)
    assert torch.allclose(_compact_direction(grad, S, Y, rho, gamma), ref, atol=1e-10 * float(ref.abs().max()))
    assert torch.allclose(ref[3], -gamma[3] * grad[3])   # no history: scaled steepest descent
