"""3D landmarks of a scan: the model's keypoints pulled to named 3D points.

Landmarks (a file, or triangulated from renders of the scan: :mod:`smplify.register.landmarks_auto`)
give a registration its semantically right start and keep the limbs on the right side while the
surface terms are still far. ``sum_k w_k rho(|kp_k - L_k|)`` with a Geman-McClure scale of
``SIGMA_CM``: the triangulated points are a few centimetres off (a 2D detector's joints are not
the model's), and a mislabelled one should stop pulling.

Data rows: ``scan_landmarks (B, K, 3)`` metres in the problem's keypoint layout and
``scan_landmark_weight (B, K)`` (0 = missing); keypoints the body does not regress are left out.
"""

from __future__ import annotations

import torch

from smplify.fitting.objective import Term
from smplify.fitting.terms.reprojection import geman_mcclure
from smplify.fitting.terms.scan_to_model import CM

__all__ = ["ScanLandmarks", "landmark_energy", "SIGMA_CM"]

SIGMA_CM = 5.0


def landmark_energy(keypoints: torch.Tensor, target: torch.Tensor, weight: torch.Tensor,
                    sigma_cm: float = SIGMA_CM) -> torch.Tensor:
    """``sum_k w_k rho(|kp_k - target_k|)`` of model keypoints against 3D landmarks.

    Args:
        keypoints: ``(B, K, 3)`` the model's keypoints, metres. target: ``(K, 3)`` or ``(B, K, 3)``.
        weight: ``(K,)`` or ``(B, K)`` (0 = no landmark). sigma_cm: Geman-McClure scale, cm.
    Returns:
        ``(B,)``.
    """
    d = keypoints - target
    return (weight * geman_mcclure((d * d).sum(-1) * (CM * CM), sigma_cm)).sum(-1)


class ScanLandmarks(Term):
    """``weight * landmark_energy`` (see the module doc)."""

    name = "scan_landmarks"
    needs = frozenset({"scan_landmarks", "scan_landmark_weight"})

    def energy(self, ev, weight):
        w = ev.data["scan_landmark_weight"]
        if ev.out.keypoint_valid is not None:
            w = w * ev.out.keypoint_valid.to(w)
        return weight * landmark_energy(ev.out.keypoints, ev.data["scan_landmarks"], w)
