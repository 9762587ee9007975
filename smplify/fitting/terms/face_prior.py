"""The weak prior on a body's face units (the hands-face anny's 52 ARKit-style blend shapes):
:class:`smplify.priors.face_prior.FacePrior`, ``sum u^2`` plus a steep wall outside ``[0, 1]``,
``(B,)``. Face keypoints decide the units they see; this holds the others at neutral."""

from __future__ import annotations

import torch

from smplify.fitting.objective import Term, scaled

__all__ = ["FacePriorTerm"]


class FacePriorTerm(Term):
    """``weight * FacePrior(face_units)`` (0 for problems without a ``face_units`` block)."""

    name = "face_prior"

    def __init__(self, prior=None):
        self.prior = prior

    def build(self, body, cfg):
        if not cfg.face_prior:
            return None, "off"
        names = getattr(body, "face_unit_names", None)
        if not names:
            return None, "off (the body has no face units)"
        from smplify.priors.face_prior import FacePrior

        return FacePriorTerm(FacePrior(tuple(names))), "l2 + range"

    def prepare(self, stage, cfg, prob, free):
        return {} if "face_units" in prob.init else None

    def energy(self, ev, weight):
        u = ev.params.get("face_units")
        if u is None:
            return torch.zeros(ev.params["pose"].shape[0])
        return scaled(weight, self.prior(u))
