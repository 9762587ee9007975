"""The model-to-scan term: model points to the scan, only where the scan has data.

Each round pairs every model point (the ``scan_model_index`` vertices of the bodies at the
problem's ``init``) with its nearest dense scan sample. A single-view scan (``scan_viewpoint``
finite: a depth camera) has data only where the sensor looked, so only the model points it could
see (:func:`~smplify.fitting.visibility.visible_from`) are paired; the unseen side is left to
the priors and the shape. The residual is point-to-plane plus ``tangential`` times the in-plane
part, so a point slides along the scan's surface instead of sticking to one sample; a point
inside the scan (under clothing) counts ``scan_inside_weight`` times (see
:mod:`~smplify.fitting.terms.scan_to_model`). Centimetres, Geman-McClure, a weighted mean
times 100, as the scan-to-model term. Without it the model could shrink into the data or
leave parts of the scan unexplained. In a ``scan_live`` round the points of the bodies being
evaluated are paired instead (with the round's visibility), at every evaluation or once they
have moved ``live_tol`` metres (:mod:`~smplify.fitting.live_pairs`; 0 by default). Points the sensor does not see are not searched.
"""

from __future__ import annotations

import numpy as np
import torch

from smplify.fitting.live_pairs import LIVE_TOL, LivePairs
from smplify.fitting.objective import Term
from smplify.fitting.scan_data import init_vertices, scan_trees, used_model
from smplify.fitting.terms.reprojection import geman_mcclure
from smplify.fitting.terms.scan_to_model import CM, _per_row, wmean
from smplify.fitting.visibility import visible_from
from smplify.render.scene import vertex_normals

__all__ = ["ModelToScan", "model_to_scan_energy", "nearest_samples", "pair_model_points"]


def model_to_scan_energy(model_points: torch.Tensor, targets: torch.Tensor, sigma_cm,
                         weight: torch.Tensor | None = None, normals: torch.Tensor | None = None,
                         tangential: float = 0.2, inside_weight=None) -> torch.Tensor:
    """``100 * mean_m w_m rho(r_m)`` of model points to their nearest scan points.

    Args:
        model_points: ``(B, M, 3)`` posed model points, metres.
        targets: ``(B, M, 3)`` their nearest scan points (no gradient), metres.
        sigma_cm: Geman-McClure scale, cm: a number or ``(B,)``.
        weight: ``(B, M)`` (0 = no scan data there), or ``None``.
        normals: ``(B, M, 3)`` the scan's unit normals at the targets, or ``None``: with them the
            residual is point-to-plane plus ``tangential`` times the in-plane part.
        inside_weight: a number or ``(B,)``: the weight of the plane distance of points inside
            the scan (behind the target's plane; needs ``normals``), ``None`` for 1. It scales
            the normal part only, so the residual is continuous where a point crosses the plane.
    Returns:
        ``(B,)``.
    """
    r = model_points - targets
    if normals is None:
        d2 = (r * r).sum(-1)
    else:
        dn = (r * normals).sum(-1)
        dn2 = dn * dn
        if inside_weight is not None:
            dn2 = torch.where(dn.detach() < 0, _per_row(inside_weight, dn) * dn2, dn2)
        d2 = dn2 + tangential * ((r * r).sum(-1) - dn * dn).clamp_min(0.0)
    return 100.0 * wmean(geman_mcclure(d2 * (CM * CM), _per_row(sigma_cm, r[..., 0])), weight)


def nearest_samples(tree, dense: np.ndarray, normals: np.ndarray, points: np.ndarray,
                    weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nearest dense samples ``(M, 3)`` and their normals of the model points ``points``
    ``(M, 3)`` (metres) from ``tree`` (a cKDTree of ``dense`` ``(Nd, 3)``). Only points of
    non-zero ``weight`` ``(M,)`` are searched: those a single-view sensor does not see lie far
    from its data, where a KD-tree query costs most, and count nothing. They get themselves as
    target and a zero normal (a zero residual, so their weight-0 terms stay exactly 0)."""
    if weight.all():
        j = tree.query(points)[1]
        return dense[j], normals[j]
    tg, nm = points.astype(np.float32, copy=True), np.zeros(points.shape, np.float32)
    on = np.flatnonzero(weight)
    if len(on):
        j = tree.query(points[on])[1]
        tg[on], nm[on] = dense[j], normals[j]
    return tg, nm


def pair_model_points(V: np.ndarray, data, faces: np.ndarray, trees: dict, idx: np.ndarray | None = None) -> dict:
    """The round's pairs of the model points ``idx`` ``(B, M)`` (default: the data's
    ``scan_model_index``) of the meshes ``V`` ``(B, V, 3)``: ``scan_model_targets``,
    ``scan_model_normals`` ``(B, M, 3)`` and ``scan_model_weight`` ``(B, M)`` (1 where a
    single-view sensor sees the point, else 0). ``trees``: :func:`~smplify.fitting.scan_data.scan_trees`."""
    d = data
    idx = used_model(d).numpy() if idx is None else idx
    view = d["scan_viewpoint"].numpy()
    B, M = idx.shape
    tg, nm, w = np.zeros((B, M, 3), np.float32), np.zeros((B, M, 3), np.float32), np.ones((B, M), np.float32)
    for b in range(B):
        tree, row = trees[int(d["scan_frame"][b])]
        mp = V[b][idx[b]]
        if np.isfinite(view[b]).all():
            n = vertex_normals(V[b], faces)
            w[b] = visible_from(V[b].astype(np.float64), n, view[b].astype(np.float64))[idx[b]]
        tg[b], nm[b] = nearest_samples(tree, d["scan_dense"][row].numpy(), d["scan_dense_normals"][row].numpy(),
                                       mp, w[b])
    return {"scan_model_targets": torch.from_numpy(tg), "scan_model_normals": torch.from_numpy(nm),
            "scan_model_weight": torch.from_numpy(w)}


class ModelToScan(Term):
    """``weight * model_to_scan_energy`` of the round's pairs (see the module doc)."""

    name = "model_to_scan"
    needs = frozenset({"vertices", "scan_dense", "scan_dense_normals", "scan_frame", "scan_viewpoint",
                       "scan_model_index", "scan_sigma_cm", "scan_inside_weight", "scan_live"})

    def __init__(self, body=None, tangential: float = 0.2, live_tol: float = LIVE_TOL):
        self.body, self.tangential = body, tangential
        self._trees: dict = {}
        self._live = LivePairs(live_tol)

    def build(self, body, priors):
        return ModelToScan(body, self.tangential, self._live.tol), "on"

    def prepare(self, stage, cfg, prob, free):
        self._live.reset()
        # the round's KD-trees, also for the live evaluations of this round (the fit that
        # prepared them evaluates next)
        self._trees = scan_trees(prob.data)
        return pair_model_points(init_vertices(self.body, prob).numpy(), prob.data, self.body.faces.numpy(),
                                 self._trees)

    def _live_targets(self, d, mp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest dense samples and their normals of the model points ``mp`` ``(A, M, 3)``."""
        q, w = mp.detach().numpy(), d["scan_model_weight"].numpy()
        frames = d["scan_frame"].tolist()

        def pair(rows):
            tg, nm = np.zeros((len(rows), *q.shape[1:]), np.float32), np.zeros((len(rows), *q.shape[1:]), np.float32)
            for i, a in enumerate(rows):
                tree, _ = self._trees[frames[a]]
                tg[i], nm[i] = nearest_samples(tree, d["scan_dense"][a].numpy(), d["scan_dense_normals"][a].numpy(),
                                               q[a], w[a])
            return tg, nm

        tg, nm = self._live.get(q, tuple(frames), pair)   # kept while the points move < live_tol
        return torch.from_numpy(tg), torch.from_numpy(nm)

    def energy(self, ev, weight):
        d = ev.data
        idx = used_model(d)
        mp = ev.out.vertices.gather(1, idx[..., None].expand(-1, -1, 3))
        tg, nm = d["scan_model_targets"], d["scan_model_normals"]
        if bool(d["scan_live"][0]):  # pairs of the bodies being evaluated (visibility: the round's)
            tg, nm = self._live_targets(d, mp)
        return weight * model_to_scan_energy(mp, tg, d["scan_sigma_cm"], d["scan_model_weight"], nm,
                                             self.tangential, d["scan_inside_weight"])
