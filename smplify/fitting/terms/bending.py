"""The bending prior: elbows and knees bent the way they bend
(:class:`smplify.priors.bending.BendingPrior`)."""

from __future__ import annotations

from smplify.fitting.objective import Term

__all__ = ["Bending"]


class Bending(Term):
    """``weight * prior(pose)``."""

    name = "bending"

    def __init__(self, prior=None):
        self.prior = prior

    def build(self, body, cfg):
        if not cfg.bending:
            return None, "off"
        try:
            from smplify.priors.bending import BendingPrior

            return Bending(BendingPrior(body)), "BendingPrior"
        except Exception as e:  # noqa: BLE001 - reported, the fit goes on without it
            return None, f"unavailable ({type(e).__name__}: {e})"

    def energy(self, ev, weight):
        return weight * self.prior(ev.params["pose"])
