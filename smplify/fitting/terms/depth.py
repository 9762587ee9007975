"""The depth anchor: the root's depth pulled towards its similar-triangles estimate."""

from __future__ import annotations

from smplify.fitting.objective import Term

__all__ = ["DepthAnchor"]


class DepthAnchor(Term):
    """``weight * ((z - z0) / z0)**2`` per problem: ``z`` the translation's depth, ``z0`` the data
    row ``depth0 (B,)`` (metres, :func:`smplify.fitting.init.estimate_depth`). The camera stage
    weights it by ``CameraStageConfig.depth_weight``; the default stages leave it at 0 (free)."""

    name = "depth"
    needs = frozenset({"depth0"})

    def energy(self, ev, weight):
        z0 = ev.data["depth0"]
        dz = (ev.params["transl"][:, 2] - z0) / z0
        return weight * dz * dz
