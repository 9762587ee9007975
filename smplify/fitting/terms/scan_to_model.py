"""The scan-to-model term: every scan point to the closest point of the model's surface.

Residuals are in centimetres, robustified by Geman-McClure (``sigma^2 d^2 / (d^2 + sigma^2)``,
:func:`~smplify.fitting.terms.reprojection.geman_mcclure`): quadratic near the surface,
saturating at ``sigma^2`` for outliers (a stray point, a hand explained by the waist) so they
stop pulling. The energy is a weighted mean over the points, times 100, so a fit within a few
millimetres has an energy of order 1-10 whatever the scan's density. A point outside the body
(its closest triangle faces it) counts ``scan_outside_weight`` times: clothing and hair lie over
the body, so the body is fitted under them (Zhang et al., "Detailed, accurate, human shape
estimation from clothed 3D scan sequences", CVPR 2017, penalise a body outside the scan more
than one inside it), where a symmetric term inflates it to the clothes.

Data rows: :mod:`smplify.fitting.scan_data`; each round finds every point's candidate
triangles (around its nearest vertices of the bodies at the problem's ``init``), or, in a
``scan_live`` round, every evaluation does on the bodies it evaluates (or once they have moved
``live_tol`` metres, :mod:`~smplify.fitting.live_pairs`; 0 by default).
"""

from __future__ import annotations

import numpy as np
import torch

from smplify.fitting.live_pairs import LIVE_TOL, LivePairs
from smplify.fitting.objective import Term
from smplify.fitting.proximity import point_to_surface_d2, ring_candidates
from smplify.fitting.scan_data import body_ring_triangles, init_vertices, used_points
from smplify.fitting.terms.reprojection import geman_mcclure

__all__ = ["ScanToModel", "scan_to_model_energy", "find_candidates", "wmean", "CM"]

#: metres -> centimetres
CM = 100.0


def wmean(rho: torch.Tensor, weight: torch.Tensor | None, side: torch.Tensor | None = None) -> torch.Tensor:
    """``(B,)`` the weighted mean of ``rho`` ``(B, N)`` over its last axis, each term also
    times ``side`` (which does not enter the normaliser: a point changing sides must not
    rescale every other point's share, or the energy jumps)."""
    if side is not None:
        rho = rho * side
    if weight is None:
        return rho.mean(-1)
    w = weight.expand_as(rho)
    return (rho * w).sum(-1) / w.sum(-1).clamp_min(1e-9)


def _per_row(x, like: torch.Tensor) -> torch.Tensor:
    """A number or ``(B,)`` as a tensor broadcasting against ``(B, N)``."""
    x = torch.as_tensor(x, dtype=like.dtype)
    return x[:, None] if x.dim() == 1 else x


def scan_to_model_energy(d2: torch.Tensor, sigma_cm, weight: torch.Tensor | None = None,
                         outside: torch.Tensor | None = None, outside_weight=1.0) -> torch.Tensor:
    """``100 * mean_n w_n s_n rho(d_n)`` of scan-to-surface squared distances.

    Args:
        d2: ``(B, N)`` squared distances of the scan points to the model surface, m^2.
        sigma_cm: Geman-McClure scale, cm: a number or ``(B,)``.
        weight: ``(N,)`` or ``(B, N)`` point weights, or ``None`` (all 1).
        outside: ``(B, N)`` bool, the points outside the body, or ``None``; those count
            ``outside_weight`` (a number or ``(B,)``) times (``s_n``; continuous, since ``rho``
            is 0 on the surface, where a point changes sides).
    Returns:
        ``(B,)``.
    """
    side = None
    if outside is not None:
        side = torch.where(outside, _per_row(outside_weight, d2), torch.ones_like(d2))
    return 100.0 * wmean(geman_mcclure(d2 * (CM * CM), _per_row(sigma_cm, d2)), weight, side)


def find_candidates(vertices: np.ndarray, points: np.ndarray, table: np.ndarray) -> torch.Tensor:
    """``(B, N, width)`` candidate triangles of the scan points ``(B, N, 3)`` on the meshes
    ``(B, V, 3)`` (:func:`~smplify.fitting.proximity.ring_candidates` with the body's ``table``)."""
    return torch.from_numpy(np.stack([ring_candidates(points[b], vertices[b], table) for b in range(len(vertices))]))


class ScanToModel(Term):
    """``weight * scan_to_model_energy`` with the outside points down-weighted (see the module doc).

    Attributes:
        width: candidate triangles a point (the two-ring of its nearest vertex, nearest first).
    """

    name = "scan_to_model"
    needs = frozenset({"vertices", "scan_points", "scan_point_weight", "scan_sigma_cm", "scan_outside_weight",
                       "scan_live"})

    def __init__(self, body=None, width: int = 16, live_tol: float = LIVE_TOL):
        self.body, self.width = body, width
        self._live = LivePairs(live_tol)

    def build(self, body, priors):
        return ScanToModel(body, self.width, self._live.tol), "on"

    def prepare(self, stage, cfg, prob, free):
        self._live.reset()
        pts, _ = used_points(prob.data)
        return {"scan_candidates": find_candidates(init_vertices(self.body, prob).numpy(), pts.numpy(),
                                                   body_ring_triangles(self.body, self.width))}

    def energy(self, ev, weight):
        d = ev.data
        pts, pw = used_points(d)
        cand = d["scan_candidates"]
        if bool(d["scan_live"][0]):  # candidates of the bodies being evaluated (kept while they move < live_tol)
            v, p = ev.out.vertices.detach().numpy(), pts.numpy()
            table = body_ring_triangles(self.body, self.width)
            cand = torch.from_numpy(self._live.get(v, tuple(d["scan_frame"].tolist()),
                                                   lambda r: (find_candidates(v[r], p[r], table).numpy(),))[0])
        hit = point_to_surface_d2(pts, ev.out.vertices, self.body.faces, cand)
        return weight * scan_to_model_energy(hit.d2, d["scan_sigma_cm"], pw, hit.outside, d["scan_outside_weight"])
