"""The face units, the head's pose and the shape solved by Gauss-Newton on the face points.

Why not more L-BFGS: the face stage's batched L-BFGS (40 iterations) stops far from the least
squares the face points allow (synthetic faces at 1-1.5 m: Pearson r of the units 0.63 in the
fitter, 0.72 after 300 iterations). The face units are blend shapes added before skinning, so
with the pose held the face points are an affine function of them; the head and neck rows
(:data:`smplify.fitting.blocks.HEAD_BONES`, 9 values) and the shape (15 for anny) are the other
unknowns. A Gauss-Newton step on them needs one batched forward pass of ``1 + n`` bodies per
problem (finite differences) and an ``n x n`` solve, and converges in a few steps.

Why the shape: the face's proportions follow it (age, gender, weight...), and a face drawn on
the body's shape makes the units take up the difference (least squares on the fitter's body at
1-1.5 m: r 0.74 with the head free, 0.78 with the shape too; through the fitter, n=24, 0.78 ->
0.80, bench_fit_hands_face.py; ``FitConfig.face_solve_shape``). The caller frees it only where a
body stage follows the solve (:mod:`smplify.fitting.hands_face`). Why not more: the spine, the translation, or a free scale of the face
trade the face's size and depth with the units (r 0.72, 0.70, 0.70).

The energy: every point's squared pixel error, weighted as the reprojection term weighs it (its
confidence; the face's points together as ``data.face_points``; iteratively reweighted by the
Geman-McClure weight at its part's scale, so an outlier costs what it costs there), plus a ridge
on the steps. The body's and the hands' points tie the shape to them: with the face's alone the
shape followed the face, the hands moved off their points (median 8.9 px against 1.7 at 2-3 m)
and the body's PA-MPJPE rose 0.8 mm. The head rows' ridge is the stronger: with the units' the
neck took up the face's error. Units outside ``[0, 1]`` are clamped and those held at a wall
leave the solve.

Why the face's own shape offset (``identity_ridge``, in the last solve, where the shape is held):
anny's shape is one for the body and the face, so a body fitted to its points draws the face
with proportions a little off, and the units take the difference up (synthetic faces at 1-1.5 m:
r 0.80 on the fitter's body, 0.89 on the true one; neither the true shape nor the true head
alone closes the gap, the fitted body is consistent only as a whole). The units are solved with
a shape offset that moves the face points alone (the shape's columns of the Jacobian, on the
face points; a ridge on its value) and is then dropped: the body keeps its shape, and the face
points fit less tightly (median 3.7 px against 0.8 of a 200 px face) for units nearer the truth
(r 0.86-0.87 against 0.80-0.81, ``bench_fit_hands_face.py``). Only on faces of
``identity_min_px`` and more: on smaller ones the points' fit is all there is to have.
"""

from __future__ import annotations

import torch

from smplify.camera import project_points
from smplify.fitting.blocks import HEAD_BONES, head_rows

__all__ = ["solve_face"]

#: Finite-difference steps: head rotation (radians), face unit (the points are affine in it), shape.
_EPS_HEAD, _EPS_UNIT, _EPS_SHAPE = 1e-3, 0.1, 1e-2


def _pixels(body, params, rows, units, shapes, dx, layout, K):
    """``(B, 1 + n, K, 2)`` pixels of the problems and of their ``n`` one-variable steps ``dx``
    (``(n, n)`` rows: the head rows' rotation deltas, the free units', the free shape values')."""
    B, n = params["pose"].shape[0], dx.shape[0]
    nh, nu = 3 * len(rows), len(units)
    steps = torch.cat([dx.new_zeros(1, n), dx])[None]  # (1, 1 + n, n)
    pose = params["pose"][:, None].repeat(1, 1 + n, 1, 1)
    pose[:, :, rows] += steps[..., :nh].reshape(1, 1 + n, len(rows), 3)
    fu = params["face_units"][:, None].repeat(1, 1 + n, 1)
    fu[:, :, units] += steps[..., nh:nh + nu]
    sh = params["shape"][:, None].repeat(1, 1 + n, 1)
    sh[:, :, shapes] += steps[..., nh + nu:]
    flat = lambda t: t.reshape(B * (1 + n), *t.shape[2:])  # noqa: E731
    rep = lambda k: flat(params[k][:, None].expand(B, 1 + n, *params[k].shape[1:]))  # noqa: E731
    out = body(flat(pose), flat(sh), rep("global_orient"), rep("transl"), layout=layout, face_units=flat(fu))
    Ks = K[:, None].expand(B, 1 + n, 3, 3).reshape(B * (1 + n), 3, 3)
    return project_points(out.keypoints, Ks).view(B, 1 + n, -1, 2)


def _free_shape(body, prob, cfg) -> list[int]:
    """Shape values the solve frees: none where a unit's problems share one shape (a video
    window), and none that the fit holds (``FitConfig.fixed_shape``)."""
    if prob.share_shape:
        return []
    held = cfg.fixed_shape if cfg.fixed_shape is not None else tuple(getattr(body, "default_fixed_shape", ()))
    return [i for i, n in enumerate(body.shape_names) if n not in held]


def _extent(target: torch.Tensor, face: torch.Tensor) -> torch.Tensor:
    """``(B,)`` the larger side in px of the box of each problem's face points (``target (B, K, 2)``
    px, ``face (B, K)`` bool; 0 without face points)."""
    inf = torch.tensor(float("inf"))
    lo = torch.where(face[..., None], target, inf).amin(1)
    hi = torch.where(face[..., None], target, -inf).amax(1)
    return torch.where(face.any(1), (hi - lo).amax(-1), torch.zeros(()))


def _step(A, g, u, nh: int, diag):
    """``(B, n)`` Gauss-Newton step ``-(A + diag)^-1 g``; a unit (variables ``nh : nh + E``, now
    ``u``) at a wall that the step pushes further out leaves the solve (clamped after)."""
    B, n = g.shape
    nu = u.shape[1]
    free = torch.ones(B, n, dtype=torch.bool)
    for _ in range(2):
        Af = A * (free[:, :, None] & free[:, None, :]) + torch.diag_embed(diag + 1e3 * (~free).float())
        step = -torch.linalg.solve(Af, (g * free)[..., None])[..., 0]
        su = step[:, nh:nh + nu]
        out = (u + su < 0) & (u <= 0) | (u + su > 1) & (u >= 1)
        if not bool(out.any()):
            break
        free[:, nh:nh + nu] &= ~out
    return step


def solve_face(body, prob, cfg, free_units: torch.Tensor, iters: int = 4, ridge: float = 1.0,
               head_ridge: float = 30.0, shape_ridge: float | None = 100.0, bones: tuple[str, ...] = HEAD_BONES,
               identity_ridge: float | None = None, identity_min_px: float = 0.0) -> dict:
    """``prob.init`` with ``face_units``, the head rows of ``pose`` and ``shape`` refitted (see the
    module doc).

    Args:
        body: a body with face units (``face_units (B, E)`` in ``prob.init``).
        prob: a hands-face :class:`~smplify.fitting.problem.FitProblem` (``target (B, K, 2)``
            pixels, ``conf (B, K)``, ``joint_class (B, K)``, ``K (B, 3, 3)``, ``scale (B,)`` px).
        cfg: the :class:`~smplify.fitting.config.FitConfig` (``data.face_sigma``, percent of
            ``scale``; ``fixed_shape``).
        free_units: ``(E,)`` bool, the units solved (the others stay as they are).
        iters: Gauss-Newton steps.
        ridge: damping in px^2 per unit^2, per face point.
        head_ridge: the same per radian^2 of the head rows (with 1 the neck took up the
            face's error and the body's head points moved, PA-MPJPE +0.4 mm at 2-3 m; 30 against
            10: 33.2 against 33.9 mm at 2-3 m, face r 0.62 / 0.64, bench_fit_hands_face.py).
        shape_ridge: the same per shape value^2; ``None``: the shape held.
        bones: the head bones solved (of :data:`~smplify.fitting.blocks.HEAD_BONES`; ``()``: none).
        identity_ridge: the face's own shape offset's ridge, px^2 per shape value^2 per face
            point; ``None``: none.
        identity_min_px: the offset only for problems whose face points span this many px.
    Returns:
        the parameters, ``prob.init``'s with ``pose``, ``face_units`` and ``shape`` replaced.
    """
    params = {k: v.detach().clone() for k, v in prob.init.items()}
    d = prob.data
    face = (d["joint_class"] == 2) & (d["conf"] > 0)  # (B, K)
    if not head_rows(body) or "face_units" not in params or not bool(face.any()):
        return params
    names = list(body.joint_names[1:])
    rows = [r for r in head_rows(body) if names[r] in bones]
    units = torch.nonzero(free_units).flatten()
    # the face's own shape offset only for faces of identity_min_px and more (their extent in the image)
    big = _extent(d["target"], face) >= identity_min_px  # (B,)
    if not bool(big.any()):
        identity_ridge = None
    fd = _free_shape(body, prob, cfg) if shape_ridge is not None or identity_ridge is not None else []
    shapes = fd if shape_ridge is not None else []
    nh, nu, ns, nf = 3 * len(rows), len(units), len(shapes), len(fd)
    ni = nf if identity_ridge is not None else 0
    eps = torch.cat([torch.full((nh,), _EPS_HEAD), torch.full((nu,), _EPS_UNIT), torch.full((nf,), _EPS_SHAPE)])
    diag = torch.cat([torch.full((nh,), float(head_ridge)), torch.full((nu,), float(ridge)),
                      torch.full((ns,), float(shape_ridge or 0.0)), torch.zeros(ni)])
    n_face = face.sum(-1).clamp_min(1).float().view(-1, 1)
    # every point as the reprojection term weighs it (the face's n points count as
    # data.face_points), per face point; the body's and hands' tie the shape to them
    part = d["part_sigma"] if "part_sigma" in d else torch.full_like(d["conf"], cfg.data.face_sigma)
    sigma = part / 100.0 * d["scale"].view(-1, 1)  # (B, K) px
    base = d["conf"] * torch.where(face, 1.0, n_face / cfg.data.face_points) * (d["conf"] > 0)
    if not ns:
        base = base * face  # without the shape, only the face points see the unknowns' steps
    B = face.shape[0]
    delta = d["target"].new_zeros(B, ni)  # the face's own shape offset: a nuisance, never applied to the body
    fm = (face & big[:, None])[:, None, :, None].float()
    Jsh = None
    with torch.no_grad():
        for _ in range(iters):
            # with the shape held its columns (the offset's) are taken once: they change little
            cols = fd if ns or Jsh is None else []
            n = nh + nu + len(cols)
            uv = _pixels(body, params, rows, units, cols, torch.diag(eps[:n]), prob.layout, d["K"])
            r = uv[:, 0] - d["target"]  # (B, K, 2)
            J = (uv[:, 1:] - uv[:, :1]) / eps[:n].view(1, -1, 1, 1)  # (B, n, K, 2)
            if cols:
                Jsh = J[:, nh + nu:]
            if ni:
                r = r + torch.einsum("bs,bskc->bkc", delta, Jsh * fm)
                J = torch.cat([J[:, :nh + nu + ns], Jsh * fm], 1)
            else:
                J = J[:, :nh + nu + ns]
            w = base * (sigma ** 2 / (sigma ** 2 + (r ** 2).sum(-1))) ** 2  # Geman-McClure IRLS weight
            Jw = J * w[:, None, :, None]
            A = torch.einsum("bikc,bjkc->bij", Jw, J) / n_face[..., None]
            g = torch.einsum("bikc,bkc->bi", Jw, r) / n_face
            u = params["face_units"][:, units]
            if ni:  # the offset's ridge is on its value (a prior), the others' on their steps
                A[:, nh + nu + ns:, nh + nu + ns:] += identity_ridge * torch.eye(ni)
                g[:, nh + nu + ns:] += identity_ridge * delta
            step = _step(A, g, u, nh, diag)
            params["pose"][:, rows] += step[:, :nh].view(-1, len(rows), 3)
            params["face_units"][:, units] = (u + step[:, nh:nh + nu]).clamp(0.0, 1.0)
            params["shape"][:, shapes] += step[:, nh + nu:nh + nu + ns]
            delta = delta + step[:, nh + nu + ns:]
    return params
