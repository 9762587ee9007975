"""The silhouette term: the body inside the person's mask, and the mask covered by the body.

The distance-transform formulation, both ways, on ``N`` surface points of the posed body
(:mod:`smplify.fitting.surface_points`) projected to the image:

- **inside**: each projected point's distance to where the body may be seen (the person's mask,
  the other people in front of them, or outside the image), read bilinearly from the distance
  transform the problem carries (``sil_dt`` over ``sil_box``; beyond the grid, its border value
  plus the distance to the grid);
- **covered**: each sampled mask pixel's distance outside the body's outline, measured along the
  outward image normals of its nearest projected points (:func:`_cover_px`), so that a pixel
  inside the body's projection costs nothing however sparse the points are.

Both are in percent of the person's 2D size (``scale``, as the reprojection term's residuals),
robustified by Geman-McClure at :data:`SIGMA` (mask errors -- a bag, a ski, a neighbour's arm
-- cost at most ``SIGMA**2`` per point, so they cannot drag the body away from its keypoints),
and averaged over the points, so the energy is about the same for a mask of any size:
``weight * (mean_s rho(d_in) + COVER * mean_m rho(d_cover))``. The rows are made by
:mod:`smplify.fitting.silhouette_rows`; a problem with ``sil_on`` 0 (no usable mask) costs 0,
and a stage sits the term out when no problem of the fit has a mask. It weighs in a stage of
its own after the search (:func:`smplify.fitting.silhouette_rows.with_silhouette`). Its weight,
cost and accuracy, and a soft rasteriser measured against it, are in ``docs/tuning.md``
("Silhouette").
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from smplify.camera import project_points
from smplify.fitting.objective import Term
from smplify.fitting.silhouette_rows import COVER_SURFACE_SAMPLES, SURFACE_SAMPLES
from smplify.fitting.surface_points import posed_surface, surface_ids
from smplify.fitting.terms.reprojection import geman_mcclure

__all__ = ["Silhouette", "silhouette_energy", "SIGMA", "COVER"]

#: Geman-McClure scale of both distances, percent of the person's 2D size.
SIGMA = 5.0
#: Weight of the covered part relative to the inside part.
COVER = 1.0
#: The surface points the mask samples look for their nearest among: the first ones of the
#: farthest-point order, themselves evenly spread (the nearest-point search costs
#: ``MASK_SAMPLES x COVER_POINTS`` per problem and evaluation; the inside part reads all of them).
COVER_POINTS = COVER_SURFACE_SAMPLES
#: A mask sample is inside the body when any of its this many nearest points says so.
NEAREST = 3

#: The robustifier of both distances.
ROBUST = geman_mcclure


def _inside_px(uv: torch.Tensor, dt: torch.Tensor, box: torch.Tensor) -> torch.Tensor:
    """``(B, N)`` pixels from ``uv (B, N, 2)`` to where the body may be (0 there), from the signed
    distances ``dt (B, G, G)`` over ``box (B, 3)`` (``x0, y0, side``)."""
    # a problem without a mask has a zero box: at least a pixel, so that its (zero-weighted)
    # energy and gradients stay finite beside the others of a batch
    x0y0, side = box[:, None, :2], box[:, None, 2:3].clamp_min(1.0)
    g = (uv - x0y0) / side * 2.0 - 1.0                                # grid_sample's [-1, 1]
    d = F.grid_sample(dt[:, None], g[:, :, None, :], mode="bilinear", padding_mode="border",
                      align_corners=False)[:, 0, :, 0]
    off = uv - torch.minimum(torch.maximum(uv, x0y0), x0y0 + side)    # beyond the grid
    # beyond a border where the body may be, it may be further on too
    return torch.relu(d + (d > 0) * (torch.sqrt((off * off).sum(-1) + 1e-12) - 1e-6))


def _cover_px(uv: torch.Tensor, n2: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
    """``(B, M)`` pixels by which each mask sample ``pts (B, M, 2)`` lies outside the body: along
    the outward normal ``n2 (B, N, 2)`` of its nearest projected points ``uv (B, N, 2)``, the
    least over the :data:`NEAREST` nearest, at least 0.

    A normal's image direction has length 1 on the body's outline and about 0 where the surface
    faces the camera, so a sample inside the projection costs nothing (some point near it faces
    the camera, or has it behind its edge) and one outside costs its distance to the outline,
    however far apart the points are along it.
    """
    with torch.no_grad():
        d2 = torch.baddbmm((uv * uv).sum(-1)[:, None], pts, uv.transpose(1, 2), alpha=-2.0)
        near = d2.topk(NEAREST, dim=-1, largest=False).indices                 # (B, M, k)
    B, M, k = near.shape
    flat = near.reshape(B, M * k, 1).expand(-1, -1, 2)
    q = torch.gather(uv, 1, flat).view(B, M, k, 2)
    n = torch.gather(n2, 1, flat).view(B, M, k, 2)
    return torch.relu(((pts[:, :, None] - q) * n).sum(-1)).amin(-1)


def image_normals(points: torch.Tensor, normals: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """``(B, N, 2)`` the image direction of the unit ``normals`` at camera-frame ``points`` (both
    ``(B, N, 3)``) under intrinsics ``K (B, 3, 3)``: where a step along the normal moves the point's
    projection, of length about 1 on the outline and 0 facing the camera."""
    z = points[..., 2:3].clamp_min(1e-3)
    f = K.diagonal(dim1=-2, dim2=-1)[:, None, :2]
    return (normals[..., :2] - normals[..., 2:3] * points[..., :2] / z) * (f / f.mean(-1, keepdim=True))


def silhouette_energy(uv: torch.Tensor, n2: torch.Tensor, data, sigma: float = SIGMA,
                      cover: float = COVER, cover_points: int = COVER_POINTS) -> torch.Tensor:
    """``(B,)`` the term's energy at weight 1 for the projected surface points ``uv (B, N, 2)``
    (pixels), their normals' image directions ``n2 (B, N, 2)`` (:func:`image_normals`) and the
    problems' rows ``data`` (``sil_*``, ``scale``; see the module docstring); the mask samples
    look for their nearest among the first ``cover_points`` points."""
    pct = (100.0 / data["scale"])[:, None]
    e_in = ROBUST((_inside_px(uv, data["sil_dt"], data["sil_box"]) * pct) ** 2, sigma).mean(-1)
    w = data["sil_ptw"]
    rc = ROBUST((_cover_px(uv[:, :cover_points], n2[:, :cover_points], data["sil_pts"]) * pct) ** 2, sigma)
    e_cover = (w * rc).sum(-1) / w.sum(-1).clamp_min(1.0)
    return data["sil_on"] * (e_in + cover * e_cover)


class Silhouette(Term):
    """``weight * (inside + COVER * covered)`` per problem (see the module docstring)."""

    name = "silhouette"
    needs = frozenset({"sil_dt", "sil_box", "sil_pts", "sil_ptw", "sil_on", "K", "scale"})

    def __init__(self, body=None, ids: torch.Tensor | None = None):
        self.body, self.ids = body, ids

    def build(self, body, cfg):
        return Silhouette(body, surface_ids(body, SURFACE_SAMPLES)), f"on ({SURFACE_SAMPLES} surface points)"

    def prepare(self, stage, cfg, prob, free):
        # Evaluations that only score candidates (free == (): hundreds of limb-flip combinations
        # at once) go without it: the ones picked are refitted with it, and compared after that.
        # The silhouette stage's own scoring of its few build candidates is the exception.
        on = prob.data.get("sil_on")
        if on is None or not bool((on > 0).any()):
            return None
        return {} if free or stage.name == "silhouette" else None

    def energy(self, ev, weight):
        pts, normals = posed_surface(self.body, ev.params, ev.out, self.ids)
        K = ev.data["K"]
        return weight * silhouette_energy(project_points(pts, K), image_normals(pts, normals, K), ev.data)
