"""Pose and shape priors trained from CMU motion capture, with their weight files.

Public API (installed as ``smplify.priors``):

- :func:`load_pose_prior` (``"gmm"`` or ``"vae"``) -> a ``torch.nn.Module`` with
  ``energy(pose (B, J-1, 3)) -> (B,)``; the classes :class:`GMMPosePrior`, :class:`VAEPosePrior`;
- :func:`load_corpus` (retargeted CMU poses per split), :func:`load_raw_corpus`;
- ``BendingPrior``, ``ShapePrior``, ``CapsulePenalty`` (from their own modules, when present).

Attributes are imported lazily, so ``import smplify.priors`` stays cheap.
"""

from __future__ import annotations

import importlib

__all__ = [
    "load_pose_prior", "GMMPosePrior", "VAEPosePrior", "load_corpus", "load_raw_corpus",
    "BendingPrior", "ShapePrior", "CapsulePenalty",
]

_LAZY = {
    "load_pose_prior": "smplify.priors.pose_prior",
    "GMMPosePrior": "smplify.priors.gmm",
    "VAEPosePrior": "smplify.priors.vae",
    "load_corpus": "smplify.priors.corpus",
    "load_raw_corpus": "smplify.priors.corpus",
    "BendingPrior": "smplify.priors.bending",
    "ShapePrior": "smplify.priors.shape_prior",
    "CapsulePenalty": "smplify.priors.capsules",
}


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'smplify.priors' has no attribute {name!r}")
    try:
        value = getattr(importlib.import_module(mod), name)
    except (ImportError, AttributeError) as exc:
        raise AttributeError(f"smplify.priors.{name} is not available ({exc})") from exc
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
