"""Load a pose prior by kind: the factory that picks :mod:`~smplify.priors.gmm` or
:mod:`~smplify.priors.vae` (both import their helpers from :mod:`~smplify.priors.pose_prior`, so
the factory lives apart from those helpers)."""

from __future__ import annotations

from pathlib import Path

from smplify.errors import ConfigError, ModelFileError

__all__ = ["load_pose_prior"]


def _default_path(kind: str, body_model_name: str) -> Path:
    from smplify.priors.corpus import DATA_DIR

    files = {("gmm", "anny"): "gmm_cmu_mb_v1.npz", ("vae", "anny"): "vae_cmu_mb_v1.pt"}
    if (kind, body_model_name) not in files:
        raise ConfigError(
            f"no shipped {kind!r} prior for body model {body_model_name!r}: shipped are "
            f"{sorted(files)}; for SMPL-family models pass path= to SMPLify's gmm_08.pkl")
    return DATA_DIR / files[(kind, body_model_name)]


def load_pose_prior(kind: str = "gmm", body_model_name: str = "anny", *, path: str | Path | None = None,
                    pose_joint_names=None):
    """The pose prior ``kind`` (``"gmm"`` or ``"vae"``) for ``body_model_name``.

    Args:
        kind: ``"gmm"`` (SMPLify-style mixture) or ``"vae"`` (VPoser-style autoencoder).
        body_model_name: ``"anny"`` for the shipped cmu_mb weights; for ``"smpl"``-family models
            give ``path`` to SMPLify's ``gmm_08.pkl`` (``kind="gmm"``).
        path: a weight file instead of the shipped one (``.npz``/``.pt`` ours, ``.pkl`` SMPLify).
        pose_joint_names: joint names of the pose tensor's columns (default: the body model's
            non-root joints, cmu_mb for anny, SMPL's 23 for a ``.pkl``).
    """
    kind = kind.lower()
    if kind not in ("gmm", "vae"):
        raise ConfigError(f"pose prior kind {kind!r} is unknown; use 'gmm' or 'vae'")
    p = Path(path) if path is not None else _default_path(kind, body_model_name)
    if not p.exists():
        raise ModelFileError(f"{p}: pose prior weights missing; rebuild them with "
                             f"`python -m smplify.priors train {kind}`")
    if kind == "gmm":
        from smplify.priors.gmm import GMMPosePrior, load_smplify_gmm

        if p.suffix == ".pkl":
            return load_smplify_gmm(p, pose_joint_names=pose_joint_names)
        return GMMPosePrior.load(p, pose_joint_names=pose_joint_names)
    from smplify.priors.vae import VAEPosePrior

    return VAEPosePrior.load(p, pose_joint_names=pose_joint_names)
