"""The gravity prior: torso, thighs and shins against the world's up, the camera's pitch and roll
marginalised (:class:`smplify.priors.gravity.GravityPrior`)."""

from __future__ import annotations

from smplify.fitting.objective import Term

__all__ = ["Gravity"]


class Gravity(Term):
    """``weight * g * prior(joints)``, ``g`` the optional data row ``gravity_weight (B,)`` (1 for a
    person upright in the image, fading to 0 for one lying across it,
    :func:`smplify.fitting.problem.gravity_weight`; 1 everywhere without it)."""

    name = "gravity"

    def __init__(self, prior=None):
        self.prior = prior

    def build(self, body, cfg):
        if not cfg.gravity:
            return None, "off"
        try:
            from smplify.priors.gravity import GravityPrior

            prior = GravityPrior.load(body.joint_names, sharpness=cfg.gravity_sharpness,
                                      pitch_sd_deg=cfg.gravity_pitch_sd_deg, roll_sd_deg=cfg.gravity_roll_sd_deg)
            return Gravity(prior), "GravityPrior"
        except Exception as e:  # noqa: BLE001 - reported, the fit goes on without it
            return None, f"unavailable ({type(e).__name__}: {e})"

    def energy(self, ev, weight):
        g = self.prior(ev.out.joints)
        fade = ev.data.get("gravity_weight")
        return weight * (g if fade is None else fade * g)
