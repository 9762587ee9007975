"""The data term: robust reprojection error of the keypoints, in percent of the person's 2D size.

Everything that weights it lives here: per keypoint, the detector's confidence cut at
``DataConfig.min_conf``, the body's validity and ``DataConfig.joint_weights``
(:func:`keypoint_weights`, applied when the problem is made); per stage, the hand and face
classes (``StageConfig.hands`` / ``face``, when ``FitConfig.hands`` / ``face``), or the torso
alone for a ``torso_only`` stage (the camera stage). The problems of SMPLify-X mode
(:func:`smplify.fitting.hands_face.switch`) carry ``part_sigma``: the hand and face points' own
robust scales (``DataConfig.hand_sigma`` / ``face_sigma``), and a dense face counts as
``DataConfig.face_points`` points.
"""

from __future__ import annotations

import numpy as np
import torch

from smplify.camera import project_points
from smplify.fitting.objective import Term, scaled

__all__ = ["geman_mcclure", "reprojection_energy", "keypoint_weights", "Reprojection"]


def geman_mcclure(d2: torch.Tensor, sigma: float) -> torch.Tensor:
    """Geman-McClure robustifier ``sigma^2 * d2 / (d2 + sigma^2)`` of squared residuals ``d2``
    (``sigma`` a number or a tensor broadcasting with ``d2``).

    Quadratic (``~d2``) for ``d2 << sigma^2``, saturating at ``sigma^2`` far away.
    """
    s2 = sigma * sigma
    return s2 * d2 / (d2 + s2)


def reprojection_energy(points3d: torch.Tensor, K: torch.Tensor, target: torch.Tensor,
                        weight: torch.Tensor, scale: torch.Tensor, sigma: float) -> torch.Tensor:
    """Robust reprojection energy per problem.

    Args:
        points3d: ``(B, K, 3)`` model keypoints in camera coordinates, metres (OpenCV axes).
        K: ``(B, 3, 3)`` intrinsics.
        target: ``(B, K, 2)`` observed keypoints, pixels.
        weight: ``(B, K)`` per-keypoint weights (confidence x term weight; 0 = ignored).
        scale: ``(B,)`` person 2D height in pixels; residuals are taken in percent of it.
        sigma: Geman-McClure scale, percent of the person's height (a number, or ``(B, K)``
            per keypoint).
    Returns:
        ``(B,)`` ``sum_k weight_k * rho(|proj_k - target_k| / scale * 100)``.
    """
    uv = project_points(points3d, K)
    d = (uv - target) * (100.0 / scale)[:, None, None]
    d2 = (d * d).sum(-1)
    return (weight * geman_mcclure(d2, sigma)).sum(-1)


def keypoint_weights(conf: np.ndarray, valid: np.ndarray, names, data_cfg) -> np.ndarray:
    """``(K,)`` the data weight of each keypoint of one person: its confidence where at least
    ``data_cfg.min_conf`` (else 0), times the body's validity ``valid (K,)`` and the named
    ``data_cfg.joint_weights``."""
    jwd = dict(data_cfg.joint_weights)
    jw = np.array([jwd.get(n, 1.0) for n in names], np.float32)
    return np.where(conf >= data_cfg.min_conf, conf, 0.0) * valid * jw


class Reprojection(Term):
    """``sum_k w_k rho(|proj_k - target_k| / scale * 100)`` (:func:`reprojection_energy`).

    Data: ``target (B, K, 2)`` pixels, ``conf (B, K)`` (:func:`keypoint_weights`), ``K (B, 3,
    3)``, ``scale (B,)`` pixels, ``joint_class (B, K)`` (0 body, 1 hand, 2 face), ``torso (B,
    K)`` bool (the keypoints of a ``torso_only`` stage).
    """

    name = "reprojection"
    needs = frozenset({"target", "conf", "K", "scale", "joint_class", "torso"})

    def prepare(self, stage, cfg, prob, free):
        d = prob.data
        if stage.torso_only:
            torso = d["torso"].float()
            n_torso = ((d["conf"] > 0).float() * torso).sum(-1)
            # problems with fewer than 2 torso points use every body keypoint
            use = torch.where((n_torso >= 2)[:, None], torso, (d["joint_class"] == 0).float())
            return {"reprojection_weight": d["conf"] * use}
        cls_w = torch.tensor([1.0, stage.hands if cfg.hands else 0.0, stage.face if cfg.face else 0.0])
        w = d["conf"] * cls_w[d["joint_class"]]
        if "part_sigma" not in d:  # a body-only problem
            return {"reprojection_weight": w}
        dc = cfg.data
        is_face = (d["joint_class"] == 2) & (d["conf"] > 0)
        n_face = is_face.sum(-1, keepdim=True).clamp_min(dc.face_points)
        w = torch.where(is_face, w * (dc.face_points / n_face), w)
        return {"reprojection_weight": w}

    def energy(self, ev, weight):
        d = ev.data
        sigma = d["part_sigma"] if "part_sigma" in d else ev.config.data.sigma
        e = reprojection_energy(ev.out.keypoints, d["K"], d["target"], d["reprojection_weight"], d["scale"], sigma)
        return scaled(weight, e)
