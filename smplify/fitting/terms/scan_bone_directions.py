"""A learned guess for the limbs a single-view scan does not show: bone directions in 3D.

A depth scan sees one side of the body; the arm behind the torso has no data, and the scan
terms let it lie anywhere out of sight (340-590 mm off at the hand on 3 of 8 bench depth scans,
docs/tuning.md). The bundled detector, run on a render of the scan from its own sensor, gives
world landmarks for every joint, hidden ones included (its learned guess). This term compares
the body's unit bone directions (its keypoints) with that guess, robustly and weighted low, so
where the scan shows the limb the scan terms win, and where it does not the guess holds it.

``sum_e c_e * d2_e / (d2_e + s^2)``, ``d2_e = |m_e - q_e|^2`` the squared chord between the
body's unit direction ``m_e`` of bone ``e`` of :data:`~smplify.fitting.terms.bone_directions.CUE_BONES`
and the guess ``q_e`` (registration frame), ``s`` the chord of ``SCALE_DEG``. A bone costs at
most ``c_e``.

Data rows: ``scan_bone_dir (B, E, 3)`` unit directions of the first ``E`` bones of ``CUE_BONES``
and ``scan_bone_conf (B, E)`` (0 = none).
"""

from __future__ import annotations

import math

import torch

from smplify.fitting.objective import Term, scaled
from smplify.fitting.terms.bone_directions import bone_ends

__all__ = ["ScanBoneDirections", "SCALE_DEG"]

#: the angle between a bone and its guess at which the cost reaches half its ceiling: the
#: detector's world landmarks of the bench's depth scans were 3-40 degrees off per limb bone
SCALE_DEG = 30.0


class ScanBoneDirections(Term):
    """See the module doc. Sits out problems without the rows."""

    name = "scan_bone_directions"
    needs = frozenset({"scan_bone_dir", "scan_bone_conf"})

    def energy(self, ev, weight):
        q = ev.data["scan_bone_dir"]
        ia, ib = bone_ends(ev.out.layout)
        ia, ib = ia[:q.shape[1]], ib[:q.shape[1]]    # the first E bones of CUE_BONES
        kp = ev.out.keypoints
        m = torch.nn.functional.normalize(kp[:, ib] - kp[:, ia], dim=-1, eps=1e-6)
        d = m - q.to(m)
        d2 = (d * d).sum(-1)
        s2 = (2.0 * math.sin(math.radians(SCALE_DEG) / 2.0)) ** 2
        c = ev.data["scan_bone_conf"].to(m)
        if ev.out.keypoint_valid is not None:
            v = ev.out.keypoint_valid.to(m)
            c = c * v[..., ia] * v[..., ib]
        return scaled(weight, (c * d2 / (d2 + s2)).sum(-1))
