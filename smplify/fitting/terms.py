"""Energy terms of the objective, and the priors they wrap.

Every term maps the batch's parameters to a ``(B,)`` energy (one value per problem); the
objective (:mod:`smplify.fitting.core`) weights and sums them per stage. The data term is the
confidence-weighted Geman-McClure reprojection error measured in percent of the person's 2D height.

Priors come from :mod:`smplify.priors` when its modules and weight files are present. When one is
missing, :func:`build_priors` says so in :attr:`PriorSet.status` (and a learned pose prior that
was asked for by name raises); only the L2 pose prior and the L2 shape pull are built in.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import torch

from smplify.camera import project_points
from smplify.errors import ConfigError, ModelFileError
from smplify.fitting.config import PriorConfig

__all__ = ["geman_mcclure", "reprojection_energy", "PriorSet", "build_priors", "l2_pose_energy", "mean_pose", "pose_inits"]


def geman_mcclure(d2: torch.Tensor, sigma: float) -> torch.Tensor:
    """Geman-McClure robustifier ``sigma^2 * d2 / (d2 + sigma^2)`` of squared residuals ``d2``.

    Quadratic (``~d2``) for ``d2 << sigma^2``, saturating at ``sigma^2`` far away.
    """
    s2 = sigma * sigma
    return s2 * d2 / (d2 + s2)


def reprojection_energy(points3d: torch.Tensor, K: torch.Tensor, target: torch.Tensor,
                        weight: torch.Tensor, scale: torch.Tensor, sigma: float) -> torch.Tensor:
    """Robust reprojection energy per problem.

    Args:
        points3d: ``(B, K, 3)`` model keypoints in camera coordinates, metres (OpenCV axes).
        K: ``(B, 3, 3)`` intrinsics.
        target: ``(B, K, 2)`` observed keypoints, pixels.
        weight: ``(B, K)`` per-keypoint weights (confidence x term weight; 0 = ignored).
        scale: ``(B,)`` person 2D height in pixels; residuals are taken in percent of it.
        sigma: Geman-McClure scale, percent of the person's height.
    Returns:
        ``(B,)`` ``sum_k weight_k * rho(|proj_k - target_k| / scale * 100)``.
    """
    uv = project_points(points3d, K)
    d = (uv - target) * (100.0 / scale)[:, None, None]
    d2 = (d * d).sum(-1)
    return (weight * geman_mcclure(d2, sigma)).sum(-1)


def l2_pose_energy(pose: torch.Tensor) -> torch.Tensor:
    """Plain L2 pose prior: ``sum`` of squared axis-angle entries, ``(B, J-1, 3) -> (B,)``."""
    return (pose * pose).flatten(1).sum(-1)


@dataclasses.dataclass
class PriorSet:
    """The priors of one fit, each a callable or ``None`` (term switched off / unavailable).

    Attributes:
        pose: ``pose (B, J-1, 3) -> (B,)``.
        shape: ``shape (B, S) -> (B,)``.
        bending: ``pose (B, J-1, 3) -> (B,)``.
        capsules: ``(params, out) -> (B,)`` interpenetration penalty of the posed joints
            ``out.joints`` (capsule radii fitted once to the mean shape's mesh).
        gravity: ``joints (B, J, 3) -> (B,)`` the gravity prior of the camera-frame joints.
        decode: VAE decoder ``z (B, L) -> pose (B, J-1, 3)`` for latent-space fitting, or ``None``.
        encode: VAE encoder ``pose -> z`` (the latent mean), or ``None``.
        latent_dim: ``L``.
        status: term name -> what was used (``"gmm (priors/data/...)"``, ``"l2 fallback"``, ``"off"``,
            ``"unavailable: <why>"``), for reports and benchmarks.
    """

    pose: Callable | None = None
    shape: Callable | None = None
    bending: Callable | None = None
    capsules: Callable | None = None
    gravity: Callable | None = None
    decode: Callable | None = None
    encode: Callable | None = None
    latent_dim: int = 0
    status: dict = dataclasses.field(default_factory=dict)


_CACHE: dict = {}


def _shape_l2(body) -> Callable:
    """L2 pull of the shape to the model's default, in units of each parameter's range."""
    lo, hi, d0 = body.shape_low.float(), body.shape_high.float(), body.shape_default.float()
    rng = torch.where(torch.isfinite(hi - lo), (hi - lo), torch.ones_like(lo)).clamp_min(1e-6)

    def energy(shape: torch.Tensor) -> torch.Tensor:
        z = (shape - d0.to(shape)) / rng.to(shape)
        return 4.0 * (z * z).sum(-1)

    return energy


#: weight of the L2 pull on joints a learned prior does not model (rigid hip bones, fingers).
UNMODELLED_L2 = 10.0


def _with_unmodelled_l2(mod, body) -> Callable:
    """``mod.energy(pose)`` plus an L2 pull to rest on the joints ``mod`` does not model."""
    names = list(body.joint_names[1:])
    modelled = set(getattr(mod, "prior_joints", names))
    rows = torch.tensor([i for i, n in enumerate(names) if n not in modelled], dtype=torch.long)

    def energy(pose: torch.Tensor) -> torch.Tensor:
        e = mod.energy(pose)
        if len(rows):
            r = pose.index_select(1, rows.to(pose.device))
            e = e + UNMODELLED_L2 * (r * r).flatten(1).sum(-1)
        return e

    return energy


def mean_pose(body) -> torch.Tensor:
    """``(J-1, 3)`` a plausible starting pose: the mean of the training corpus when it exists for
    this body (rotation vectors averaged per joint), else the rest pose."""
    key = ("mean_pose", id(body))
    if key not in _CACHE:
        pose = torch.zeros(body.num_pose_joints, 3)
        try:
            from smplify.priors.corpus import load_corpus  # type: ignore

            c = load_corpus("train", body.name)
            if c.shape[1:] == pose.shape:
                pose = torch.as_tensor(c, dtype=torch.float32).mean(0)
        except Exception:  # noqa: BLE001 - no corpus: start from the rest pose
            pass
        _CACHE[key] = pose
    return _CACHE[key]


def pose_inits(body, n: int, seed: int = 0) -> torch.Tensor:
    """``(n, J-1, 3)`` diverse plausible starting poses: the corpus mean first, then the centres of
    a k-means (``n - 1`` clusters, joint rotation vectors) of the training corpus. Rest poses fill
    in when there is no corpus for this body."""
    key = ("pose_inits", id(body), n, seed)
    if key in _CACHE:
        return _CACHE[key]
    out = [mean_pose(body)]
    if n > 1:
        try:
            from smplify.priors.corpus import load_corpus  # type: ignore

            c = torch.as_tensor(load_corpus("train", body.name), dtype=torch.float32).flatten(1)
            g = torch.Generator().manual_seed(seed)
            cent = c[torch.randperm(len(c), generator=g)[: n - 1]].clone()
            for _ in range(15):
                lab = torch.cdist(c, cent).argmin(1)
                for k in range(n - 1):
                    m = lab == k
                    if bool(m.any()):
                        cent[k] = c[m].mean(0)
            # most populated clusters first
            counts = torch.bincount(torch.cdist(c, cent).argmin(1), minlength=n - 1)
            cent = cent[torch.argsort(counts, descending=True)]
            out += list(cent.view(n - 1, -1, 3))
        except Exception:  # noqa: BLE001 - no corpus
            out += [torch.zeros(body.num_pose_joints, 3)] * (n - 1)
    _CACHE[key] = torch.stack(out)
    return _CACHE[key]


def build_priors(body, cfg: PriorConfig) -> PriorSet:
    """Instantiate the priors ``cfg`` asks for, for ``body`` (cached per body and config).

    Raises:
        ModelFileError: ``cfg.pose_prior`` is ``"gmm"``/``"vae"`` and that prior cannot be loaded.
    """
    key = (id(body), cfg)
    if key in _CACHE:
        return _CACHE[key]
    ps = PriorSet()
    # pose prior
    if cfg.pose_prior == "none":
        ps.status["pose"] = "off"
    elif cfg.pose_prior == "l2":
        ps.pose = l2_pose_energy
        ps.status["pose"] = "l2"
    else:
        try:
            from smplify.priors.pose_prior import load_pose_prior  # type: ignore
        except ImportError as e:
            raise ModelFileError(
                f"pose prior {cfg.pose_prior!r} is not available in this build ({e}); "
                "use --pose-prior l2 or none") from None
        try:
            mod = load_pose_prior(cfg.pose_prior, body_model_name=body.name)
        except Exception as e:  # noqa: BLE001 - any failure to load is a missing prior for the user
            raise ModelFileError(f"cannot load the {cfg.pose_prior!r} pose prior for {body.name!r}: {e}; "
                                 "use --pose-prior l2 or none") from None
        mod = mod.eval()
        for p in mod.parameters():
            p.requires_grad_(False)
        ps.pose = _with_unmodelled_l2(mod, body)
        ps.status["pose"] = cfg.pose_prior
        if cfg.pose_prior == "vae":
            ps.decode = getattr(mod, "decode", None)
            ps.encode = getattr(mod, "encode", None)
            ps.latent_dim = int(getattr(mod, "latent_dim", 32))
        if cfg.pose_space == "vae_latent" and ps.decode is None:
            raise ConfigError("the VAE pose prior has no decode(); cannot fit in its latent space")
    # shape prior
    if not cfg.shape:
        ps.status["shape"] = "off"
    else:
        try:
            from smplify.priors.shape_prior import ShapePrior  # type: ignore
            sp = ShapePrior(body)
            ps.shape = sp
            ps.status["shape"] = "ShapePrior"
        except Exception as e:  # noqa: BLE001
            ps.shape = _shape_l2(body)
            ps.status["shape"] = f"l2 fallback ({type(e).__name__}: {e})"
    # bending prior
    if not cfg.bending:
        ps.status["bending"] = "off"
    else:
        try:
            from smplify.priors.bending import BendingPrior  # type: ignore
            ps.bending = BendingPrior(body)
            ps.status["bending"] = "BendingPrior"
        except Exception as e:  # noqa: BLE001
            ps.status["bending"] = f"unavailable ({type(e).__name__}: {e})"
    # capsules
    if not cfg.capsules:
        ps.status["capsules"] = "off"
    else:
        try:
            from smplify.priors.capsules import CapsulePenalty  # type: ignore
            cp = CapsulePenalty(body)
            caps = cp.fit(body.shape_default.float()[None])

            def capsule_energy(params, out, _cp=cp, _caps=caps):
                return _cp(out.joints, _caps)

            ps.capsules = capsule_energy
            ps.status["capsules"] = "CapsulePenalty (radii of the mean shape)"
        except Exception as e:  # noqa: BLE001
            ps.status["capsules"] = f"unavailable ({type(e).__name__}: {e})"
    # gravity
    if not cfg.gravity:
        ps.status["gravity"] = "off"
    else:
        try:
            from smplify.priors.gravity import GravityPrior  # type: ignore
            ps.gravity = GravityPrior.load(body.joint_names, sharpness=cfg.gravity_sharpness,
                                           pitch_sd_deg=cfg.gravity_pitch_sd_deg,
                                           roll_sd_deg=cfg.gravity_roll_sd_deg)
            ps.status["gravity"] = "GravityPrior"
        except Exception as e:  # noqa: BLE001
            ps.status["gravity"] = f"unavailable ({type(e).__name__}: {e})"
    for k, v in ps.status.items():
        if v.startswith("unavailable"):
            warnings.warn(f"smplify fitting: {k} prior {v}", stacklevel=2)
    _CACHE[key] = ps
    return ps
