"""VPoser-style variational autoencoder pose prior (our own architecture and training).

The encoder maps the prior joints' rotations (as flattened rotation matrices, so any axis-angle,
``10 pi`` included, maps continuously) through an MLP to ``q(z | pose) = N(mu, diag(exp(logvar)))``,
``z`` in ``R^32``; the decoder maps ``z`` through an MLP to a continuous 6-D rotation per joint
(two columns, orthonormalised by Gram-Schmidt, Zhou et al. 2019) and then to axis-angle. Trained
with the ELBO: reconstruction ``sum_j ||R_j - R^_j||_F^2`` plus ``beta * KL(q || N(0, I))``.

Fitting uses it in two ways: optimise ``z`` and pose with ``decode(z)`` while penalising
:meth:`VAEPosePrior.latent_energy` ``||z||^2``; or penalise a pose directly with
:meth:`VAEPosePrior.energy` ``||mu(pose)||^2 + rec_weight * sum_j ||R_j - R^_j||_F^2`` (the
latent norm plus how far the pose is from its own reconstruction, i.e. from the learned manifold).
"""

from __future__ import annotations

import pickle
import time
from pathlib import Path

import numpy as np
import roma
import torch
from torch import nn

from smplify.errors import ModelFileError, check_shape
from smplify.priors.pose_prior import PRIOR_JOINTS_CMU_MB, joint_indices

__all__ = ["VAEPosePrior", "train_vae", "vae_figures", "VAE_FILE"]

VAE_FILE = "vae_cmu_mb_v1.pt"


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-2], sizes[1:-1]):
        layers += [nn.Linear(a, b), nn.LeakyReLU(0.2)]
    layers.append(nn.Linear(sizes[-2], sizes[-1]))
    return nn.Sequential(*layers)


class VAEPosePrior(nn.Module):
    """VAE pose prior over ``prior_joints`` with a ``latent``-D latent space.

    Args:
        prior_joints: the joints it models (default :data:`PRIOR_JOINTS_CMU_MB`).
        pose_joint_names: the joints of the pose tensor's columns (default anny cmu_mb's 30).
        latent: latent size (32). hidden: MLP width (512). beta: KL weight used in training.
        rec_weight: weight of the reconstruction term in :meth:`energy` (default ``2 / beta``).
    """

    def __init__(self, prior_joints=PRIOR_JOINTS_CMU_MB, pose_joint_names=None, *, latent: int = 32,
                 hidden: int = 512, beta: float = 0.01, rec_weight: float | None = None) -> None:
        super().__init__()
        from smplify.priors.mocap import CMU_MB_BONES

        self.prior_joints = tuple(prior_joints)
        self.pose_joint_names = tuple(pose_joint_names if pose_joint_names is not None
                                      else CMU_MB_BONES[1:])
        self._index = joint_indices(self.prior_joints, self.pose_joint_names)
        n = len(self.prior_joints)
        self.config = {"latent": latent, "hidden": hidden, "beta": beta,
                       "rec_weight": float(rec_weight if rec_weight is not None else 2.0 / beta)}
        self.latent = latent
        self.encoder = _mlp([9 * n, hidden, hidden, 2 * latent])
        self.decoder = _mlp([latent, hidden, hidden, 6 * n])

    @property
    def latent_dim(self) -> int:
        """Size of the latent space (32 for the shipped weights)."""
        return self.latent

    @property
    def num_pose_joints(self) -> int:
        return len(self.pose_joint_names)

    def _rotmats(self, pose: torch.Tensor) -> torch.Tensor:
        check_shape("pose", tuple(pose.shape), (None, self.num_pose_joints, 3))
        return roma.rotvec_to_rotmat(pose[:, self._index])

    def encode(self, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``pose (B, J-1, 3)`` axis-angle -> ``(mu, logvar)``, each ``(B, latent)``."""
        R = self._rotmats(pose)
        h = self.encoder(R.reshape(R.shape[0], -1).to(self.encoder[0].weight.dtype))
        mu, logvar = h.chunk(2, dim=-1)
        return mu, logvar.clamp(-12.0, 6.0)

    def decode_rotmat(self, z: torch.Tensor) -> torch.Tensor:
        """``z (B, latent)`` -> ``(B, n, 3, 3)`` rotation matrices of the prior joints."""
        six = self.decoder(z).reshape(z.shape[0], -1, 3, 2)
        return roma.special_gramschmidt(six)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """``z (B, latent)`` -> ``pose (B, J-1, 3)`` axis-angle (joints outside the prior: 0)."""
        check_shape("z", tuple(z.shape), (None, self.latent))
        aa = roma.rotmat_to_rotvec(self.decode_rotmat(z))
        pose = torch.zeros(z.shape[0], self.num_pose_joints, 3, dtype=aa.dtype, device=aa.device)
        pose[:, self._index] = aa
        return pose

    def reconstruct(self, pose: torch.Tensor) -> torch.Tensor:
        """``decode(mu(pose))``: the pose projected on the learned manifold, ``(B, J-1, 3)``."""
        return self.decode(self.encode(pose)[0])

    @staticmethod
    def latent_energy(z: torch.Tensor) -> torch.Tensor:
        """``(B,)`` ``||z||^2`` (the prior term when optimising in the latent space)."""
        return (z * z).sum(-1)

    def energy(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B,)`` ``||mu||^2 + rec_weight * sum_j ||R_j - R^_j||_F^2`` of ``pose (B, J-1, 3)``."""
        R = self._rotmats(pose)
        mu, _ = self.encode(pose)
        Rh = self.decode_rotmat(mu).to(R.dtype)
        rec = ((R - Rh) ** 2).sum(dim=(-1, -2, -3))
        return (mu * mu).sum(-1).to(R.dtype) + self.config["rec_weight"] * rec

    forward = energy

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``(n, J-1, 3)`` decodes of ``z ~ N(0, I)``."""
        z = torch.randn(n, self.latent, generator=generator)
        return self.decode(z.to(self.encoder[0].weight))

    def save(self, path: str | Path, **meta) -> Path:
        """Write ``{"config", "prior_joints", "state_dict", "meta"}`` with ``torch.save``, atomically."""
        from smplify.util.atomic import atomic_torch_save

        blob = {"config": dict(self.config), "prior_joints": list(self.prior_joints),
                "state_dict": {k: v.detach().cpu().float() for k, v in self.state_dict().items()},
                "meta": {k: (float(v) if isinstance(v, (int, float, np.floating)) else str(v))
                         for k, v in meta.items()}}
        return atomic_torch_save(path, blob)

    @classmethod
    def load(cls, path: str | Path, pose_joint_names=None) -> "VAEPosePrior":
        """Load our ``.pt`` (tensors, names and numbers only: ``weights_only=True``)."""
        path = Path(path)
        try:
            blob = torch.load(path, map_location="cpu", weights_only=True)
            cfg = blob["config"]
            model = cls(blob["prior_joints"], pose_joint_names, latent=int(cfg["latent"]),
                        hidden=int(cfg["hidden"]), beta=float(cfg["beta"]),
                        rec_weight=float(cfg["rec_weight"]))
            model.load_state_dict(blob["state_dict"])
        except (OSError, KeyError, RuntimeError, TypeError, ValueError, EOFError,
                pickle.UnpicklingError) as exc:
            raise ModelFileError(f"{path}: not a VAE prior file ({exc}); rebuild it with "
                                 "`python -m smplify.priors train vae`") from exc
        return model.eval()


def _elbo_terms(model: VAEPosePrior, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    R = model._rotmats(pose)
    mu, logvar = model.encode(pose)
    z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
    rec = ((R - model.decode_rotmat(z)) ** 2).sum(dim=(-1, -2, -3)).mean()
    kl = 0.5 * (mu * mu + logvar.exp() - 1.0 - logvar).sum(-1).mean()
    return rec, kl


def vae_figures(model: VAEPosePrior, pose: np.ndarray, seed: int = 0, deg: float = 30.0) -> dict:
    """Held-out figures: reconstruction error (degrees per joint) and energy of ``pose`` vs the
    same poses with ``deg`` random rotation noise per prior joint."""
    from smplify.priors.pose_prior import add_rotation_noise, geodesic_deg

    g = torch.Generator().manual_seed(seed)
    p = torch.as_tensor(pose, dtype=torch.float32)
    noisy = add_rotation_noise(p, deg, model._index, generator=g)
    out = {"test_frames": len(p)}
    with torch.no_grad():
        for tag, x in (("test", p), (f"noisy{deg:.0f}", noisy)):
            rec = model.reconstruct(x)
            err = geodesic_deg(rec[:, model._index], x[:, model._index])
            e = model.energy(x)
            mu, _ = model.encode(x)
            out[f"rec_err_deg_{tag}"] = round(float(err.mean()), 2)
            out[f"latent_sq_{tag}_mean"] = round(float((mu * mu).sum(-1).mean()), 2)
            out[f"energy_{tag}_mean"] = round(float(e.mean()), 2)
            out[f"_energy_{tag}"] = e.numpy()
    e0, e1 = out.pop("_energy_test"), out.pop(f"_energy_noisy{deg:.0f}")
    out["noisy_above_test_p95"] = round(float((e1 > np.percentile(e0, 95)).mean()), 4)
    return out


def train_vae(ctx, *, epochs: int = 30, max_seconds: float = 420.0, batch: int = 512,
              lr: float = 2e-3, beta: float = 0.01, hidden: int = 256) -> dict:
    """Train on the train split (plus its mirror), validate, write ``vae_cmu_mb_v1.pt``.

    Runs ``epochs`` epochs (one-cycle learning-rate schedule; deterministic for a given seed and
    thread count), or stops early, saying so, after ``max_seconds`` on a very busy machine.
    """
    from smplify.priors.corpus import load_corpus
    from smplify.priors.mocap import CMU_MB_BONES
    from smplify.priors.pose_prior import mirror_pose

    torch.manual_seed(ctx.seed)
    corpus = ctx.data_file("corpus_anny_v1.npz")
    train = load_corpus("train", path=corpus)
    train = torch.from_numpy(np.concatenate([train, mirror_pose(train, CMU_MB_BONES[1:])]))
    val = torch.from_numpy(load_corpus("val", path=corpus))
    model = VAEPosePrior(beta=beta, hidden=hidden)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    steps_per_epoch = (len(train) + batch - 1) // batch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=epochs * steps_per_epoch,
                                                pct_start=0.05)
    g = torch.Generator().manual_seed(ctx.seed)
    t0, ep = time.perf_counter(), 0
    for ep in range(epochs):
        model.train()
        perm = torch.randperm(len(train), generator=g)
        tot = [0.0, 0.0]
        for i in range(steps_per_epoch):
            x = train[perm[i * batch:(i + 1) * batch]]
            rec, kl = _elbo_terms(model, x)
            loss = rec + beta * kl
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot[0] += float(rec.detach()) / steps_per_epoch
            tot[1] += float(kl.detach()) / steps_per_epoch
        elapsed = time.perf_counter() - t0
        if ctx.verbose and (ep % 5 == 0 or ep == epochs - 1):
            with torch.no_grad():
                model.eval()
                vr, vk = _elbo_terms(model, val)
            print(f"   epoch {ep:3d} ({elapsed:5.0f} s): train rec {tot[0]:.4f} kl {tot[1]:.1f} | "
                  f"val rec {float(vr):.4f} kl {float(vk):.1f}", flush=True)
        if elapsed > max_seconds and ep < epochs - 1:
            print(f"   stopping early after {ep + 1} of {epochs} epochs: the {max_seconds:.0f} s "
                  "budget is spent (a busy machine); the weights differ from a full run")
            break
    model.eval()
    model.save(ctx.out_dir / VAE_FILE, epochs=ep + 1, train_frames=len(train), seed=ctx.seed)
    model = VAEPosePrior.load(ctx.out_dir / VAE_FILE)
    figs = {"train_frames": len(train), "epochs": ep + 1, "hidden": hidden,
            "train_seconds": round(time.perf_counter() - t0, 1)}
    figs.update(vae_figures(model, load_corpus("test", path=corpus), seed=ctx.seed))
    return figs
