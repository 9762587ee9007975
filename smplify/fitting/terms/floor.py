"""The floor: each person's lowest points rest on the image's ground plane (optional, off by default).

The plane ``u . X = f`` (camera frame, metres) has the world's up ``u`` and a height ``f`` shared
by everyone in an image (or a clip); both are estimated from the fitted people
(:mod:`smplify.fitting.floor`), which then refit with this term. A person's contact height is a
soft minimum of their keypoints' heights along ``u`` (the feet when standing, the seat and heels
when sitting on the floor, the hands and knees when crawling: whatever is lowest), so no contact
labels are needed; the cost saturates beyond a few decimetres, so a person who jumps or lies on a
sofa pays a bounded price and keeps the 2D's answer.

Data rows: ``floor_up (B, 3)`` unit up, ``floor_height (B,)`` metres (``f``), ``floor_weight (B,)``
(0: the person sits it out), ``floor_mask (B, K)`` the keypoints that may touch the floor.
"""

from __future__ import annotations

import torch

from smplify.fitting.objective import Term

__all__ = ["Floor", "contact_height", "FLOOR_SCALE_M", "SOFTMIN_M"]

#: Distance from the floor (metres) at which the cost is 1; it saturates at 4 (a Geman-McClure of
#: twice this scale): a foot 5 cm off costs 1, a jump of 40 cm about 3.8.
FLOOR_SCALE_M = 0.05
#: The soft minimum's temperature (metres): points within a few centimetres of the lowest share
#: the pull (both feet of a person standing on them).
SOFTMIN_M = 0.02


def contact_height(keypoints: torch.Tensor, up: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``(B,)`` soft minimum (metres) of the heights ``up . X`` of the ``mask``-ed keypoints
    ``keypoints (B, K, 3)``; ``up (B, 3)`` unit vectors, ``mask (B, K)`` bool."""
    h = (keypoints * up[:, None]).sum(-1)
    h = torch.where(mask, h, torch.full_like(h, 1e3))
    return -SOFTMIN_M * torch.logsumexp(-h / SOFTMIN_M, dim=-1)


class Floor(Term):
    """``weight * w * GM(((l - f) / FLOOR_SCALE_M)^2, 2)`` per problem, ``l`` the person's
    :func:`contact_height`, ``f`` the floor's (``floor_height``), ``w`` the row ``floor_weight``.
    Sits out fits without a floor (no ``floor_up`` row)."""

    name = "floor"
    needs = frozenset({"floor_up", "floor_height", "floor_weight", "floor_mask"})

    def prepare(self, stage, cfg, prob, free):
        return None if "floor_up" not in prob.data else {}

    def energy(self, ev, weight):
        d = ev.data
        l = contact_height(ev.out.keypoints, d["floor_up"], d["floor_mask"])
        r2 = ((l - d["floor_height"]) / FLOOR_SCALE_M) ** 2
        return weight * d["floor_weight"] * 4.0 * r2 / (r2 + 4.0)
