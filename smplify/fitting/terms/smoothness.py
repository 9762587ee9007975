"""Temporal smoothness of a window of frames: second differences (accelerations) of the 3D
keypoints, joint rotation matrices, root rotation matrix and translation.

Rotations are compared as rotation matrices, not axis-angles, because a body facing the camera
has a root rotation near pi, where axis-angles jump. Units: keypoint and translation
accelerations in centimetres per frame^2, rotation-matrix accelerations times 100 (centimetres
on a 1 m lever), squared and summed, each times its weight; a unit's energy is spread evenly
over its frames. The previous window's last frames (the optional ``smoothness_prefix_*`` rows)
enter as constants, so that there is no kink at the boundary.
"""

from __future__ import annotations

import roma
import torch

from smplify.fitting.objective import Term, scaled

__all__ = ["Smoothness", "smoothness_data"]

_PREFIX = ("orient", "pose", "transl", "keypoints")


def _accel(x: torch.Tensor) -> torch.Tensor:
    return x[2:] - 2.0 * x[1:-1] + x[:-2]


def smoothness_data(M: int, weights: tuple[float, float, float, float], prefix: dict | None) -> dict:
    """The data rows of one window of ``M`` frames (one unit).

    Args:
        weights: the accelerations' weights ``(keypoints, pose, orient, transl)``.
        prefix: ``pose (P, J-1, 3)``, ``global_orient (P, 3)``, ``transl (P, 3)``,
            ``keypoints3d (P, K, 3)`` of the previous window's last ``P`` frames, or ``None``.
    Returns:
        ``smoothness_weights (M, 4)`` (float64: the weights as given) and, with a prefix,
        ``smoothness_prefix_orient (M, P, 3, 3)``, ``_pose (M, P, J-1, 3, 3)``, ``_transl (M, P,
        3)``, ``_keypoints (M, P, K, 3)``: every frame's row holds its window's prefix.
    """
    rows = {"smoothness_weights": torch.tensor(weights, dtype=torch.float64).expand(M, 4)}
    if prefix is not None:
        pre = (roma.rotvec_to_rotmat(prefix["global_orient"]), roma.rotvec_to_rotmat(prefix["pose"]),
               prefix["transl"], prefix["keypoints3d"])
        rows |= {f"smoothness_prefix_{k}": v[None].expand(M, *v.shape) for k, v in zip(_PREFIX, pre)}
    return rows


class Smoothness(Term):
    """The acceleration energy of every unit (a window of ``group_size`` frames) of the batch.

    Data: ``smoothness_weights (B, 4)`` and the optional prefix rows (:func:`smoothness_data`;
    all problems of a batch have a prefix or none). The keypoints the body does not regress
    (``out.keypoint_valid``) are left out.
    """

    name = "smoothness"
    needs = frozenset({"smoothness_weights"})

    def energy(self, ev, weight):
        M = ev.group_size
        p, kp_all, d = ev.params, ev.out.keypoints, ev.data
        valid = ev.out.keypoint_valid
        valid = (torch.ones(kp_all.shape[1]) if valid is None else valid.float())[None, :, None]
        has_prefix = "smoothness_prefix_transl" in d
        units = []
        for a in range(0, kp_all.shape[0], M):
            u = slice(a, a + M)
            R = roma.rotvec_to_rotmat(p["global_orient"][u])
            Rj = roma.rotvec_to_rotmat(p["pose"][u])
            t, kp = p["transl"][u], kp_all[u]
            if has_prefix:
                R, Rj = torch.cat([d["smoothness_prefix_orient"][a], R]), torch.cat([d["smoothness_prefix_pose"][a], Rj])
                t, kp = torch.cat([d["smoothness_prefix_transl"][a], t]), torch.cat([d["smoothness_prefix_keypoints"][a], kp])
            if t.shape[0] < 3:
                units.append(torch.zeros(M, dtype=t.dtype))
                continue
            w_kp, w_pose, w_orient, w_transl = (float(w) for w in d["smoothness_weights"][a])
            e = (w_transl * (100.0 * _accel(t)).pow(2).sum()
                 + w_orient * (100.0 * _accel(R)).pow(2).sum()
                 + w_pose * (100.0 * _accel(Rj)).pow(2).sum()
                 + w_kp * ((100.0 * _accel(kp)) * valid).pow(2).sum())
            units.append((e / M).expand(M))
        return scaled(weight, units[0] if len(units) == 1 else torch.cat(units))
