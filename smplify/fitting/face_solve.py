"""The face units and the head's pose solved by Gauss-Newton on the face points, the body held.

Why not more L-BFGS: the face stage's batched L-BFGS (40 iterations) stops far from the least
squares the face points allow (synthetic faces at 1-1.5 m, units fitted on the fitter's body:
Pearson r 0.63 in the fitter, 0.72 after 300 iterations, 0.74 at convergence). The face units
are blend shapes added before skinning, so with the pose held the face points are an affine
function of them, and the head and neck rows (:data:`smplify.fitting.blocks.HEAD_BONES`) are 9
more unknowns: a Gauss-Newton step on those ``9 + E`` unknowns needs one batched forward pass of
``1 + 9 + E`` bodies per problem (finite differences) and a small linear solve, and converges in
a few steps. More freedom for the head (the spine, the shape, the translation, a free scale of
the face) makes it worse: the face's size and depth trade with the units (least squares on the
true body with a free similarity of the face: r 0.73 against 0.89).

The energy: the face points' squared pixel error, each weighted by its confidence and the
Geman-McClure weight of the reprojection term at the face's scale (iteratively reweighted, so an
outlier costs what it costs there), plus a ridge on the unit and head steps; units outside
``[0, 1]`` are clamped and those held at a wall leave the solve.
"""

from __future__ import annotations

import torch

from smplify.camera import project_points
from smplify.fitting.blocks import HEAD_BONES, head_rows

__all__ = ["solve_face"]

#: Finite-difference steps: head rotation (radians) and face unit (the points are affine in it).
_EPS_HEAD, _EPS_UNIT = 1e-3, 0.1


def _pixels(body, params, rows, units, dx, layout):
    """``(B, 1 + n, K, 2)`` pixels of the problems and of their ``n`` one-variable steps ``dx``
    (``(n, 9 + E)`` rows: head rows' rotation deltas, then the free units' deltas)."""
    B = params["pose"].shape[0]
    n = dx.shape[0]
    nh = 3 * len(rows)
    steps = torch.cat([dx.new_zeros(1, dx.shape[1]), dx])  # (1 + n, 9 + E)
    pose = params["pose"][:, None].repeat(1, 1 + n, 1, 1)
    pose[:, :, rows] = pose[:, :, rows] + steps[None, :, :nh].reshape(1, 1 + n, len(rows), 3)
    fu = params["face_units"][:, None].repeat(1, 1 + n, 1)
    fu[:, :, units] = fu[:, :, units] + steps[None, :, nh:]
    rep = lambda k: params[k][:, None].expand(B, 1 + n, *params[k].shape[1:]).reshape(B * (1 + n), *params[k].shape[1:])  # noqa: E731
    out = body(pose.reshape(B * (1 + n), *pose.shape[2:]), rep("shape"), rep("global_orient"), rep("transl"),
               layout=layout, face_units=fu.reshape(B * (1 + n), -1))
    return out.keypoints.view(B, 1 + n, -1, 3), pose, fu


def solve_face(body, prob, cfg, free_units: torch.Tensor, iters: int = 4, ridge: float = 1.0,
               head_ridge: float = 10.0, bones: tuple[str, ...] = HEAD_BONES) -> dict:
    """``prob.init`` with ``face_units`` and the head rows of ``pose`` refitted (see the module doc).

    Args:
        body: a body with face units (``face_units (B, E)`` in ``prob.init``).
        prob: a hands-face :class:`~smplify.fitting.problem.FitProblem` (``target (B, K, 2)``
            pixels, ``conf (B, K)``, ``joint_class (B, K)``, ``K (B, 3, 3)``, ``scale (B,)`` px).
        cfg: the :class:`~smplify.fitting.config.FitConfig` (``data.face_sigma``, percent of ``scale``).
        free_units: ``(E,)`` bool, the units solved (the others stay as they are).
        iters: Gauss-Newton steps.
        ridge: damping in px^2 per unit^2, per face point.
        head_ridge: the same per radian^2 of the head rows (10: with 1 the neck took up the
            face's error and the body's head points moved, PA-MPJPE +0.4 mm at 2-3 m).
        bones: the head bones solved (of :data:`~smplify.fitting.blocks.HEAD_BONES`; ``()``: the units alone).
    Returns:
        the parameters, ``prob.init``'s with ``pose`` and ``face_units`` replaced.
    """
    params = {k: v.detach().clone() for k, v in prob.init.items()}
    names = list(body.joint_names[1:])
    rows = [r for r in head_rows(body) if names[r] in bones]
    d = prob.data
    face = (d["joint_class"] == 2) & (d["conf"] > 0)  # (B, K)
    if not head_rows(body) or "face_units" not in params or not bool(face.any()):
        return params
    units = torch.nonzero(free_units).flatten()
    nh, nu = 3 * len(rows), len(units)
    dx = torch.diag(torch.cat([torch.full((nh,), _EPS_HEAD), torch.full((nu,), _EPS_UNIT)]))
    sigma = (cfg.data.face_sigma / 100.0 * d["scale"]).view(-1, 1)  # (B, 1) px
    n_face = face.sum(-1).clamp_min(1).float().view(-1, 1, 1)
    diag = torch.cat([torch.full((nh,), float(head_ridge)), torch.full((nu,), float(ridge))])
    with torch.no_grad():
        for _ in range(iters):
            X, _, _ = _pixels(body, params, rows, units, dx, prob.layout)
            B, N = X.shape[:2]
            Ks = d["K"][:, None].expand(B, N, 3, 3).reshape(B * N, 3, 3)
            uv = project_points(X.reshape(B * N, -1, 3), Ks).view(B, N, -1, 2)
            r = uv[:, 0] - d["target"]  # (B, K, 2)
            J = (uv[:, 1:] - uv[:, :1]) / dx.diagonal().view(1, -1, 1, 1)  # (B, n, K, 2)
            r2 = (r ** 2).sum(-1)
            w = d["conf"] * face * (sigma ** 2 / (sigma ** 2 + r2)) ** 2  # Geman-McClure IRLS weight
            Jw = J * w[:, None, :, None]
            A = torch.einsum("bikc,bjkc->bij", Jw, J) / n_face
            g = torch.einsum("bikc,bkc->bi", Jw, r) / n_face[:, 0]
            free = torch.ones(B, nh + nu, dtype=torch.bool)
            u_now = params["face_units"][:, units]
            for _ in range(2):  # units at a wall that the step pushes further out leave the solve
                Af = A * (free[:, :, None] & free[:, None, :]) + torch.diag_embed(diag + 1e3 * (~free).float())
                step = -torch.linalg.solve(Af, (g * free)[..., None])[..., 0]
                out = (u_now + step[:, nh:] < 0) & (u_now <= 0) | (u_now + step[:, nh:] > 1) & (u_now >= 1)
                if not bool(out.any()):
                    break
                free[:, nh:] &= ~out
            params["pose"][:, rows] += step[:, :nh].view(B, len(rows), 3)
            params["face_units"][:, units] = (u_now + step[:, nh:]).clamp(0.0, 1.0)
    return params
