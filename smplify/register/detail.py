"""SMPL+D: free per-vertex offsets ``D`` in the rest pose on top of the fitted body.

With the body's parameters fixed, linear blend skinning is linear in the rest positions, so the
posed offset mesh is ``base + A_v D_v`` with ``A_v`` ``(3, 3)`` each vertex's blended bone
rotation, read off three forwards of unit offsets (any body model, no access to its skinning
weights needed). Each evaluation is then a batched matrix product plus the scan terms, the
coupling and the Laplacian (:mod:`smplify.register.offset_terms`), weighted by name as in the
body stages. ``D`` lives in the rest pose, so the offset mesh re-poses with the body.
"""

from __future__ import annotations

import numpy as np
import torch

from smplify.fitting.optimizer import energy_and_grad, lbfgs_batched
from smplify.register.offset_terms import coupling_energy, laplacian_energy, uniform_laplacian
from smplify.register.proximity import point_to_surface_d2
from smplify.register.scan_energy import ScanTarget, _candidates, _nearest, _vertex_faces, make_round
from smplify.register.scan_terms import model_to_scan_energy, scan_to_model_energy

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


def fit_offsets(body, p: dict, target: ScanTarget, stages, offsets0: torch.Tensor | None = None,
                candidates: int = 2) -> tuple[torch.Tensor, list]:
    """Fit rest-pose offsets ``D`` ``(B, V, 3)`` (metres) for the fixed bodies ``p`` (``B`` of them,
    frame ``b % T`` of ``target``). Returns ``(D, [(stage name, evaluations)])``."""
    base, A = skinning_jacobian(body, p)
    B, V = base.shape[:2]
    faces_np, faces_t = body.faces.numpy(), body.faces
    lap = uniform_laplacian(faces_np, V)
    vf = _vertex_faces(faces_np, V)
    all_idx = torch.arange(V)
    D = torch.zeros(B, V, 3) if offsets0 is None else offsets0.clone()
    T = target.frames
    log = []
    for stage in stages:
        w, sigma = stage.weight, stage.sigma_cm
        evals = 0
        for _ in range(stage.rounds):
            with torch.no_grad():
                posed = base + (A @ D.unsqueeze(-1)).squeeze(-1)
            rnd = make_round(posed, faces_np, target, all_idx)

            def energy(x, idx, rnd=rnd):
                d = x.view(len(idx), V, 3)
                v = base[idx] + (A[idx] @ d.unsqueeze(-1)).squeeze(-1)
                fr = idx % T
                d2, _ = point_to_surface_d2(target.points[fr], v, faces_t, _candidates(v, target, fr, vf, candidates))
                e = w("scan_to_model") * scan_to_model_energy(d2, sigma, target.point_weight[fr])
                if w("model_to_scan") > 0:
                    tg, nm = _nearest(v, target, fr)
                    e = e + w("model_to_scan") * model_to_scan_energy(v, tg, sigma, rnd.model_weight[idx], nm)
                e = e + w("coupling") * coupling_energy(d) + w("laplacian") * laplacian_energy(d, lap)
                return e

            x, _, st = lbfgs_batched(energy_and_grad(energy), D.reshape(B, -1), max_iters=stage.iters,
                                     max_step=0.005)
            D = x.view(B, V, 3).detach()
            evals += st.evaluations
        log.append((stage.name, evals))
    return D, log
