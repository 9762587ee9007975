"""The interpenetration penalty of the posed joints' capsules
(:class:`smplify.priors.capsules.CapsulePenalty`, radii fitted once to the mean shape's mesh)."""

from __future__ import annotations

from smplify.fitting.objective import Term

__all__ = ["Capsules"]


class Capsules(Term):
    """``weight * penalty(joints, capsules)``."""

    name = "capsules"

    def __init__(self, penalty=None, capsules=None):
        self.penalty, self.capsules = penalty, capsules

    def build(self, body, cfg):
        if not cfg.capsules:
            return None, "off"
        try:
            from smplify.priors.capsules import CapsulePenalty

            cp = CapsulePenalty(body)
            return Capsules(cp, cp.fit(body.shape_default.float()[None])), "CapsulePenalty (radii of the mean shape)"
        except Exception as e:  # noqa: BLE001 - reported, the fit goes on without it
            return None, f"unavailable ({type(e).__name__}: {e})"

    def energy(self, ev, weight):
        return weight * self.penalty(ev.out.joints, self.capsules)
