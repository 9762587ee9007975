"""The joint anchor: the body's joints held near where an earlier fit put them.

For a refinement after the search (the silhouette stage,
:func:`smplify.fitting.search.silhouette_stage`): the mask may move what does not move the
joints -- the shape, a limb's twist, the body as a whole -- while the depths of the limbs, which
a silhouette cannot tell apart, stay those the keypoints' search chose.
"""

from __future__ import annotations

from smplify.fitting.objective import Term

__all__ = ["JointAnchor"]


class JointAnchor(Term):
    """``weight * mean_j |(J_j - J_0) - (A_j - A_0)|^2`` per problem, in cm^2: ``J (B, J, 3)`` the
    body's joints (camera frame, metres), ``A`` the data row ``anchor_joints (B, J, 3)``, both
    relative to their root joint (index 0), so the body may move as a whole."""

    name = "joint_anchor"
    needs = frozenset({"anchor_joints"})

    def energy(self, ev, weight):
        j, a = ev.out.joints, ev.data["anchor_joints"]
        d = (j - j[:, :1]) - (a - a[:, :1])
        return weight * 1e4 * (d * d).sum(-1).mean(-1)
