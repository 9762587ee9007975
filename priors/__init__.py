"""Pose and shape priors trained from CMU motion capture, with their weight files.

Public API (installed as ``smplify.priors``):

- :func:`load_pose_prior` (``"gmm"`` or ``"vae"``) -> a ``torch.nn.Module`` with
  ``energy(pose (B, J-1, 3)) -> (B,)``; the classes :class:`GMMPosePrior`, :class:`VAEPosePrior`;
- :func:`load_corpus` (retargeted CMU poses per split), :func:`load_raw_corpus`;
- ``BendingPrior``, ``ShapePrior``, ``CapsulePenalty``, ``GravityPrior`` (from their own modules,
  when present).

Attributes are imported lazily, so ``import smplify.priors`` stays cheap.
"""

from __future__ import annotations

from smplify._lazy import lazy_exports

__all__ = [
    "load_pose_prior", "GMMPosePrior", "VAEPosePrior", "load_corpus", "load_raw_corpus",
    "BendingPrior", "ShapePrior", "CapsulePenalty", "GravityPrior",
]

_LAZY = {
    "load_pose_prior": "smplify.priors.load_prior",
    "GMMPosePrior": "smplify.priors.gmm",
    "VAEPosePrior": "smplify.priors.vae",
    "load_corpus": "smplify.priors.corpus",
    "load_raw_corpus": "smplify.priors.corpus",
    "BendingPrior": "smplify.priors.bending",
    "ShapePrior": "smplify.priors.shape_prior",
    "CapsulePenalty": "smplify.priors.capsules",
    "GravityPrior": "smplify.priors.gravity",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__, missing_is_attribute_error=True)
