"""The bidirectional robust point-to-surface energies of a registration, ``(B,)`` per problem.

Residuals are in centimetres and robustified by Geman-McClure
(:func:`smplify.fitting.terms.geman_mcclure`, ``sigma^2 d^2 / (d^2 + sigma^2)``): quadratic near
the surface, saturating at ``sigma^2`` for outliers (a stray point, a hand explained by the
waist) so they stop pulling. Both terms are weighted means over their points, times 100, so a
fit within a few millimetres has energies of order 1-10 whatever the scan's density.

- :func:`scan_to_model_energy`: every scan point to the closest point of the model's surface
  (:func:`smplify.register.proximity.point_to_surface_d2`): the model must explain the scan.
- :func:`model_to_scan_energy`: model vertices to their nearest scan point, only where the scan
  has data (the caller's weights: visible from a single-view sensor, not in a hole), so the
  model does not shrink into the data or leave parts of the scan unexplained.
"""

from __future__ import annotations

import torch

from smplify.fitting.terms import geman_mcclure

__all__ = ["CM", "scan_to_model_energy", "model_to_scan_energy", "landmark_energy"]

#: metres -> centimetres
CM = 100.0


def _wmean(rho: torch.Tensor, weight: torch.Tensor | None) -> torch.Tensor:
    if weight is None:
        return rho.mean(-1)
    w = weight.expand_as(rho)
    return (rho * w).sum(-1) / w.sum(-1).clamp_min(1e-9)


def scan_to_model_energy(d2: torch.Tensor, sigma_cm: float, weight: torch.Tensor | None = None) -> torch.Tensor:
    """``100 * mean_n w_n rho(d_n)`` of scan-to-surface squared distances.

    Args:
        d2: ``(B, N)`` squared distances of the scan points to the model surface, m^2.
        sigma_cm: Geman-McClure scale, cm.
        weight: ``(N,)`` or ``(B, N)`` point weights, or ``None`` (all 1).
    Returns:
        ``(B,)``.
    """
    return 100.0 * _wmean(geman_mcclure(d2 * (CM * CM), sigma_cm), weight)


def model_to_scan_energy(model_points: torch.Tensor, targets: torch.Tensor, sigma_cm: float,
                         weight: torch.Tensor | None = None, normals: torch.Tensor | None = None,
                         tangential: float = 0.2) -> torch.Tensor:
    """``100 * mean_m w_m rho(r_m)`` of model points to their nearest scan points.

    Args:
        model_points: ``(B, M, 3)`` posed model vertices, metres.
        targets: ``(B, M, 3)`` their nearest scan points (no gradient), metres.
        sigma_cm: Geman-McClure scale, cm.
        weight: ``(B, M)`` (0 = no scan data there), or ``None``.
        normals: ``(B, M, 3)`` the scan's unit normals at the targets, or ``None``: with them the
            residual is point-to-plane plus ``tangential`` times the in-plane part (slides along
            the surface instead of sticking to one sample).
    Returns:
        ``(B,)``.
    """
    r = model_points - targets
    if normals is None:
        d2 = (r * r).sum(-1)
    else:
        dn = (r * normals).sum(-1)
        d2 = dn * dn + tangential * ((r * r).sum(-1) - dn * dn).clamp_min(0.0)
    return 100.0 * _wmean(geman_mcclure(d2 * (CM * CM), sigma_cm), weight)


def landmark_energy(keypoints: torch.Tensor, target: torch.Tensor, weight: torch.Tensor,
                    sigma_cm: float) -> torch.Tensor:
    """``sum_k w_k rho(|kp_k - target_k|)`` of model keypoints against 3D landmarks.

    Args:
        keypoints: ``(B, K, 3)`` the model's keypoints, metres. target: ``(K, 3)`` or ``(B, K, 3)``.
        weight: ``(K,)`` (0 = no landmark). sigma_cm: Geman-McClure scale, cm.
    Returns:
        ``(B,)``.
    """
    d = keypoints - target
    return (weight * geman_mcclure((d * d).sum(-1) * (CM * CM), sigma_cm)).sum(-1)
