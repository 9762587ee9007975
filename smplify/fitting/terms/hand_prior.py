"""The finger prior of a body with three-phalanx fingers (the hands-face anny): soft joint
limits and the coupling of distal to proximal flexion (:class:`smplify.priors.hand_prior.HandPrior`,
from published anatomical ranges), ``(B,)`` in radians squared.

It governs the hand bones (:attr:`~smplify.body.anny_hands_face.AnnyHandsFace.hand_joint_names`)
in place of the pose prior's L2 pull to rest (:mod:`smplify.fitting.terms.pose_prior` leaves
them out when this term is built): within their ranges the fingers bend as the hand keypoints
say, a hand with no keypoints keeps the pose it starts from (nothing pulls it), and the limits
hold what 2D cannot tell (a finger bent backwards projects like one bent forwards).
"""

from __future__ import annotations

from smplify.fitting.objective import Term, scaled

__all__ = ["HandPriorTerm", "has_fingers"]


def has_fingers(body) -> bool:
    """Whether ``body`` has the finger bones :class:`~smplify.priors.hand_prior.HandPrior` knows."""
    return bool(getattr(body, "hand_joint_names", None)) and hasattr(body, "rest_bone_frames")


class HandPriorTerm(Term):
    """``weight * (limits(pose) + PriorConfig.hand_coupling * coupling(pose) + PriorConfig.hand_hinge *
    hinge(pose))``."""

    name = "hand_prior"

    def __init__(self, prior=None, coupling: float = 1.0, hinge: float = 0.0):
        self.prior, self.coupling, self.hinge = prior, coupling, hinge

    def build(self, body, cfg):
        if not cfg.hand_prior:
            return None, "off"
        if not has_fingers(body):
            return None, "off (the body has no finger bones)"
        from smplify.priors.hand_prior import HandPrior

        prior = HandPrior(body)
        if len(prior.joint_names) == 0:
            return None, "off (none of the body's bones has finger limits)"
        return (HandPriorTerm(prior, cfg.hand_coupling, cfg.hand_hinge),
                f"limits + coupling x{cfg.hand_coupling:g} + hinges x{cfg.hand_hinge:g}")

    def energy(self, ev, weight):
        return scaled(weight, self.prior(ev.params["pose"], 1.0, self.coupling, self.hinge))
