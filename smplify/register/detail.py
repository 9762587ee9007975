"""SMPL+D: free per-vertex offsets ``D`` in the rest pose on top of the fitted body.

With the body's parameters fixed, linear blend skinning is linear in the rest positions, so the
posed offset mesh is ``base + A_v D_v`` with ``A_v`` ``(3, 3)`` each vertex's blended bone
rotation, read off three forwards of unit offsets (any body model, no access to its skinning
weights needed). Each evaluation is then a batched matrix product plus the scan terms, the
coupling and the Laplacian (:mod:`smplify.fitting.offset_terms`), weighted by name as in the
body stages. ``D`` lives in the rest pose, so the offset mesh re-poses with the body.
"""

from __future__ import annotations

import numpy as np
import torch

from smplify.fitting.optimizer import energy_and_grad, lbfgs_batched
from smplify.fitting.proximity import point_to_surface_d2
from smplify.fitting.scan_data import body_ring_triangles, scan_trees
from smplify.fitting.terms.model_to_scan import model_to_scan_energy, pair_model_points
from smplify.fitting.terms.scan_to_model import find_candidates, scan_to_model_energy
from smplify.fitting.offset_terms import coupling_energy, laplacian_energy, uniform_laplacian

__all__ = ["skinning_jacobian", "fit_offsets"]


def skinning_jacobian(body, p: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """``(base (B, V, 3), A (B, V, 3, 3))``: posed vertices without offsets and the linear map from
    rest-pose offsets to posed displacements."""
    B, V = p["pose"].shape[0], body.num_vertices
    cols = []
    with torch.no_grad():
        base = body(p["pose"], p["shape"], p["global_orient"], p["transl"], vertices=True).vertices
        for k in range(3):
            e = torch.zeros(1, V, 3)
            e[..., k] = 1.0
            v = body(p["pose"], p["shape"], p["global_orient"], p["transl"], vertices=True, rest_offsets=e).vertices
            cols.append(v - base)
    return base, torch.stack(cols, -1)


def fit_offsets(body, p: dict, data, stages, offsets0: torch.Tensor | None = None) -> tuple[torch.Tensor, list]:
    """Fit rest-pose offsets ``D`` ``(B, V, 3)`` (metres) for the fixed bodies ``p`` (``B`` of
    them), each against its row of the scan data ``data``
    (:func:`~smplify.register.scan_problem.frame_rows` picked per body). Both scan terms are
    symmetric here: the offsets are there to explain the clothing the body lies under.
    Returns ``(D, [(stage name, iterations)])``."""
    base, A = skinning_jacobian(body, p)
    B, V = base.shape[:2]
    faces_np, faces_t = body.faces.numpy(), body.faces
    lap = uniform_laplacian(faces_np, V)
    table = body_ring_triangles(body)
    trees = scan_trees(data)
    every = np.broadcast_to(np.arange(V), (B, V))
    pts, pw = data["scan_points"], data["scan_point_weight"]
    D = torch.zeros(B, V, 3) if offsets0 is None else offsets0.clone()
    log = []
    for stage in stages:
        w, sigma = stage.weight, stage.sigma_cm
        iters = 0
        for _ in range(stage.rounds):
            with torch.no_grad():
                posed = base + (A @ D.unsqueeze(-1)).squeeze(-1)
            cand = find_candidates(posed.numpy(), pts.numpy(), table)
            pair = pair_model_points(posed.numpy(), data, faces_np, trees, every)
            tg, nm, mw = pair["scan_model_targets"], pair["scan_model_normals"], pair["scan_model_weight"]

            def energy(x, idx, cand=cand, tg=tg, nm=nm, mw=mw):
                d = x.view(len(idx), V, 3)
                v = base[idx] + (A[idx] @ d.unsqueeze(-1)).squeeze(-1)
                hit = point_to_surface_d2(pts[idx], v, faces_t, cand[idx])
                e = w("scan_to_model") * scan_to_model_energy(hit.d2, sigma, pw[idx])
                if w("model_to_scan") > 0:
                    e = e + w("model_to_scan") * model_to_scan_energy(v, tg[idx], sigma, mw[idx], nm[idx])
                return e + w("coupling") * coupling_energy(d) + w("laplacian") * laplacian_energy(d, lap)

            x, _, st = lbfgs_batched(energy_and_grad(energy), D.reshape(B, -1), max_iters=stage.iters,
                                     max_step=0.005)
            D = x.view(B, V, 3).detach()
            iters += int(st.iterations.max())
        log.append((stage.name, iters))
    return D, log
