"""The pose prior: a learned density of joint rotations (GMM or VAE), or an L2 pull to rest.

``PriorConfig.pose_prior="auto"`` (the default) takes the shipped GMM where one exists for the
body's rig (anny's cmu_mb, also with fingers and a face: the joints it does not model get an L2
pull, except the hand bones the hand prior governs) and the L2 prior elsewhere (SMPL-family files: the shipped priors are not trained on their
rig). A learned prior asked for by name fails loudly when it cannot
be loaded.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from smplify.errors import ConfigError, ModelFileError
from smplify.fitting.objective import Term

__all__ = ["PosePrior", "l2_pose_energy", "UNMODELLED_L2"]

#: weight of the L2 pull on joints a learned prior does not model (rigid hip bones, fingers).
UNMODELLED_L2 = 10.0


def l2_pose_energy(pose: torch.Tensor) -> torch.Tensor:
    """Plain L2 pose prior: ``sum`` of squared axis-angle entries, ``(B, J-1, 3) -> (B,)``."""
    return (pose * pose).flatten(1).sum(-1)


def _with_unmodelled_l2(mod, body, governed: frozenset[str] = frozenset()) -> Callable:
    """``mod.energy(pose)`` plus an L2 pull to rest on the joints ``mod`` does not model, except
    ``governed`` (joints another prior holds: the fingers under the hand prior)."""
    names = list(body.joint_names[1:])
    modelled = set(getattr(mod, "prior_joints", names)) | set(governed)
    rows = torch.tensor([i for i, n in enumerate(names) if n not in modelled], dtype=torch.long)

    def energy(pose: torch.Tensor) -> torch.Tensor:
        e = mod.energy(pose)
        if len(rows):
            r = pose.index_select(1, rows.to(pose.device))
            e = e + UNMODELLED_L2 * (r * r).flatten(1).sum(-1)
        return e

    return energy


def _load(kind: str, body, *, auto: bool):
    """The learned prior module ``kind`` for ``body``, frozen; ``None`` when ``auto`` and none is
    shipped for its rig."""
    try:
        from smplify.priors.load_prior import load_pose_prior
        from smplify.priors.pose_prior import PRIOR_JOINTS_CMU_MB
    except ImportError as e:
        raise ModelFileError(f"pose prior {kind!r} is not available in this build ({e}); "
                             "use --pose-prior l2 or none") from None
    # the shipped priors are filed under anny, the body of their rig
    rig = "anny" if set(PRIOR_JOINTS_CMU_MB) <= set(body.joint_names) else body.name
    columns = None if body.name == rig else body.joint_names[1:]
    try:
        mod = load_pose_prior(kind, body_model_name=rig, pose_joint_names=columns)
    except ConfigError:
        if auto:  # no shipped prior for this rig
            return None
        raise
    except Exception as e:  # noqa: BLE001 - any failure to load is a missing prior for the user
        raise ModelFileError(f"cannot load the {kind!r} pose prior for {body.name!r}: {e}; "
                             "use --pose-prior l2 or none") from None
    mod = mod.eval()
    for p in mod.parameters():
        p.requires_grad_(False)
    return mod


def _hand_bones(body, cfg) -> frozenset[str]:
    """The bones the hand prior governs when it is built for ``body`` (its hand bones), else none."""
    from smplify.fitting.terms.hand_prior import has_fingers

    if not (cfg.hand_prior and has_fingers(body)):
        return frozenset()
    return frozenset(n for side in body.hand_joint_names.values() for n in side)


class PosePrior(Term):
    """``weight * prior(pose)``; in the VAE's latent space ``weight * |z|^2 / 2``."""

    name = "pose_prior"

    def __init__(self, prior: Callable | None = None, latent=None):
        self.prior, self.latent = prior, latent

    def build(self, body, cfg):
        kind = cfg.pose_prior
        if kind == "none":
            return None, "off"
        mod = None if kind == "l2" else _load("gmm" if kind == "auto" else kind, body, auto=kind == "auto")
        if mod is None:
            why = "" if kind == "l2" else f" (auto: no shipped pose prior for the {body.name} rig)"
            return PosePrior(l2_pose_energy), f"l2{why}"
        latent = None
        if cfg.pose_space == "vae_latent":
            if getattr(mod, "decode", None) is None:
                raise ConfigError("the VAE pose prior has no decode(); cannot fit in its latent space")
            latent = mod
        return PosePrior(_with_unmodelled_l2(mod, body, _hand_bones(body, cfg)), latent), \
            "gmm" if kind == "auto" else kind

    def energy(self, ev, weight):
        z = ev.latent
        if z is not None:
            return weight * 0.5 * (z * z).sum(-1)
        return weight * self.prior(ev.params["pose"])
