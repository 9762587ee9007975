"""The built-in energy terms, registered in the order their energies are summed.

One file per term; each is a :class:`~smplify.fitting.objective.Term` registered below. See
:mod:`smplify.fitting.objective` for the protocol and how to add one.
"""

from __future__ import annotations

from smplify.fitting.objective import PriorSet, build_priors, register
from smplify.fitting.retrieval import mean_pose, pose_inits  # starting poses, importable here too
from smplify.fitting.terms.bending import Bending
from smplify.fitting.terms.bone_directions import BoneDirections
from smplify.fitting.terms.capsules import Capsules
from smplify.fitting.terms.depth import DepthAnchor
from smplify.fitting.terms.face_prior import FacePriorTerm
from smplify.fitting.terms.floor import Floor
from smplify.fitting.terms.gravity import Gravity
from smplify.fitting.terms.hand_prior import HandPriorTerm
from smplify.fitting.terms.height import Height
from smplify.fitting.terms.joint_anchor import JointAnchor
from smplify.fitting.terms.model_to_scan import ModelToScan
from smplify.fitting.terms.pose_prior import PosePrior, l2_pose_energy
from smplify.fitting.terms.reprojection import Reprojection, geman_mcclure, reprojection_energy
from smplify.fitting.terms.scan_bone_directions import ScanBoneDirections
from smplify.fitting.terms.scan_landmarks import ScanLandmarks
from smplify.fitting.terms.scan_to_model import ScanToModel
from smplify.fitting.terms.shape_prior import ShapePriorTerm
from smplify.fitting.terms.silhouette import Silhouette
from smplify.fitting.terms.smoothness import Smoothness

__all__ = ["geman_mcclure", "reprojection_energy", "l2_pose_energy", "PriorSet", "build_priors",
           "mean_pose", "pose_inits", "BUILTIN_TERMS"]

#: the built-in terms, in the order of the sum (the order the defaults were tuned with).
BUILTIN_TERMS = (Reprojection, DepthAnchor, PosePrior, ShapePriorTerm, Bending, Capsules, Gravity, Smoothness,
                 BoneDirections, Height, Floor, ScanToModel, ModelToScan, ScanLandmarks,
                 HandPriorTerm, FacePriorTerm, Silhouette, JointAnchor, ScanBoneDirections)
for _t in BUILTIN_TERMS:
    register(_t)
