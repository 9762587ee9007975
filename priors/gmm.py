"""SMPLify-style Gaussian-mixture pose prior: the module, our EM fit, and a gmm_08.pkl loader.

The mixture (Bogo et al. 2016, Sec. 3) has ``K`` full-covariance Gaussians (SMPLify's 8; ours
ships 16) over the body joints' axis-angle rotations (global orientation excluded). SMPLify
replaces the sum over components by the best single one, so the energy is

    E(x) = min_k [ 0.5 (x - mu_k)^T Sigma_k^-1 (x - mu_k) + c_k ] - min_k c_k,
    c_k = -log w_k + 0.5 log det Sigma_k + 0.5 D log(2 pi),

the negative log-likelihood of the best component, shifted by the constant ``min_k c_k`` so that
``E >= 0`` (0 at the mean of the most likely component). ``x`` is the ``D = 3 n`` vector of the
prior's joints' axis-angles, picked from the body's pose tensor by joint name.

Optionally (``untwisted`` joints, ``python -m smplify.priors train gmm --gmm-untwisted ...``) the
mixture models only the *swing* of some joints, where their bone points, and their twist about
the bone gets a Gaussian of its own, ``0.5 ((twist - mean) / sd)^2`` (:func:`swing_twist
<smplify.priors.pose_prior.swing_twist>`): the motion capture's upper-arm twists are narrow
(Human3.6M's S7 holds its arm at a twist beyond CMU's 99th percentile). The shipped file has no
untwisted joints: over 20 EM seeds it did not beat the plain mixture on Human3.6M by the margin
set beforehand (see ``smplify.fitting.config``'s tuning record).

The EM (:func:`fit_gmm`) is ours, in torch float64: k-means++ initialisation, a few Lloyd
steps, then EM with ``reg * I`` added to every covariance. :func:`load_smplify_gmm` reads
SMPLify's official ``gmm_08.pkl`` (keys ``means (8, 69)``, ``covars (8, 69, 69)``, ``weights (8,)``, SMPL joints
1..23) with a restricted unpickler that builds numpy arrays and nothing else.
"""

from __future__ import annotations

import io
import pickle
import time
from pathlib import Path

import numpy as np
import torch

from smplify.errors import ModelFileError, check_shape
from smplify.priors.pose_prior import PRIOR_JOINTS_CMU_MB, compose_twist, joint_indices, swing_twist

__all__ = ["GMMPosePrior", "fit_gmm", "load_smplify_gmm", "train_gmm", "gmm_figures"]

GMM_FILE = "gmm_cmu_mb_v1.npz"


def _whitened(x: torch.Tensor, means: torch.Tensor, whiten: torch.Tensor) -> torch.Tensor:
    """``(B, K, D)`` ``A_k (x - mu_k)`` of ``x`` ``(B, D)`` for every component (means ``(K, D)``,
    whitening ``(K, D, D)``): ``0.5 |.|^2`` is the component's Mahalanobis term."""
    return torch.einsum("kij,bkj->bki", whiten, x[:, None, :] - means)


class _MinComponentEnergy(torch.autograd.Function):
    """:meth:`GMMPosePrior.energy` as one autograd node: ``min_k 0.5 |A_k (x - mu_k)|^2 + c_k`` of
    the prior's joints ``x``, whose gradient is ``A_k*^T A_k* (x - mu_k*)`` for the minimising
    component (4 operations instead of autograd's 15 nodes; the fit evaluates it about a hundred
    times)."""

    @staticmethod
    def forward(ctx, pose, index, means, whiten, const):
        B = pose.shape[0]
        y = _whitened(pose.index_select(1, index).reshape(B, -1), means, whiten)
        e, k = (0.5 * (y * y).sum(-1) + const).min(-1)
        ctx.save_for_backward(y[torch.arange(B, device=k.device), k], whiten.index_select(0, k), index)
        ctx.pose_shape = pose.shape
        return e

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gE):
        yk, Ak, index = ctx.saved_tensors
        gx = torch.einsum("bij,bi->bj", Ak, yk * gE[:, None])
        g = torch.zeros(ctx.pose_shape, dtype=gx.dtype, device=gx.device)
        g.index_add_(1, index, gx.view(gx.shape[0], -1, 3))
        return g, None, None, None, None


class GMMPosePrior(torch.nn.Module):
    """Mixture-of-Gaussians pose prior (SMPLify's max-component energy).

    Args:
        means: ``(K, D)`` component means (axis-angle, radians, ``D = 3 * len(prior_joints)``).
        covars: ``(K, D, D)`` covariances (radians^2).
        weights: ``(K,)`` mixture weights (normalised here).
        prior_joints: the joints of the ``D`` dimensions, in order.
        pose_joint_names: the joints of the pose tensor's columns (e.g. ``body.joint_names[1:]``).
        untwisted: prior joints whose twist about their bone is left out of the mixture: it models
            their swing (:func:`~smplify.priors.pose_prior.swing_twist`), and the twist gets its
            own Gaussian, ``0.5 ((twist - twist_mean) / twist_sd)^2`` (none where ``twist_sd`` is
            0). Empty (the default, and SMPLify's) models the whole rotations.
        twist_axes: ``(n, 3)`` those joints' unit rest bone axes (the pose's axes).
        twist_mean, twist_sd: ``(n,)`` radians.
    """

    def __init__(self, means, covars, weights, prior_joints, pose_joint_names=None, *,
                 untwisted=(), twist_axes=None, twist_mean=None, twist_sd=None) -> None:
        super().__init__()
        means = np.asarray(means, dtype=np.float64)
        covars = np.asarray(covars, dtype=np.float64)
        weights = np.asarray(weights, dtype=np.float64)
        k, d = means.shape
        if covars.shape != (k, d, d) or weights.shape != (k,) or d != 3 * len(prior_joints):
            raise ModelFileError(f"GMM arrays disagree: means {means.shape}, covars {covars.shape}, "
                                 f"weights {weights.shape}, {len(prior_joints)} joints")
        weights = weights / weights.sum()
        chol = np.linalg.cholesky(covars)
        # precision P = Sigma^-1 = A^T A with A = chol^-1, so maha = ||A (x - mu)||^2
        # torch's triangular solve, not scipy's: scipy.linalg's import costs every fit process ~0.1 s
        # (the float32 whitening matrices come out bit for bit the same)
        L = torch.from_numpy(chol)
        A = torch.linalg.solve_triangular(L, torch.eye(d, dtype=L.dtype).expand_as(L), upper=False).numpy()
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(1)
        const = -np.log(weights) + 0.5 * logdet + 0.5 * d * np.log(2 * np.pi)
        self.prior_joints = tuple(prior_joints)
        self.pose_joint_names = tuple(pose_joint_names) if pose_joint_names is not None else None
        self.register_buffer("means", torch.tensor(means, dtype=torch.float32))
        self.register_buffer("whiten", torch.tensor(A, dtype=torch.float32))
        self.register_buffer("const", torch.tensor(const - const.min(), dtype=torch.float32))
        self._const_min = float(const.min())  # what the energies are shifted by
        self.register_buffer("weights", torch.tensor(weights, dtype=torch.float32))
        self.register_buffer("sample_chol", torch.tensor(chol, dtype=torch.float32))
        names = self.pose_joint_names or self.prior_joints
        self._index = joint_indices(self.prior_joints, names)
        self._num_pose = len(names)
        self._index_t = None
        self.untwisted = tuple(untwisted)
        n = len(self.untwisted)
        if n:
            arrs = [np.asarray(a, dtype=np.float64) for a in (twist_axes, twist_mean, twist_sd)]
            if arrs[0].shape != (n, 3) or arrs[1].shape != (n,) or arrs[2].shape != (n,):
                raise ModelFileError(f"GMM twist arrays disagree with its {n} untwisted joints")
            self._twist_cols = joint_indices(self.untwisted, names)
        else:
            arrs = [np.zeros((0, 3)), np.zeros(0), np.zeros(0)]
            self._twist_cols = []
        self.register_buffer("twist_axes", torch.tensor(arrs[0], dtype=torch.float32))
        self.register_buffer("twist_mean", torch.tensor(arrs[1], dtype=torch.float32))
        self.register_buffer("twist_sd", torch.tensor(arrs[2], dtype=torch.float32))

    def _untwist(self, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(B, J-1, 3)`` pose with the untwisted joints replaced by their swing, and ``(B,)``
        their twists' energy (zeros when no joint is untwisted)."""
        if not self._twist_cols:
            return pose, pose.new_zeros(pose.shape[0])
        cols = self._twist_cols
        swing, twist = swing_twist(pose[:, cols], self.twist_axes.to(pose.dtype))
        pose = pose.clone()
        pose[:, cols] = swing
        d = torch.remainder(twist - self.twist_mean.to(pose.dtype) + np.pi, 2 * np.pi) - np.pi
        sd = self.twist_sd.to(pose.dtype)
        e = torch.where(sd > 0, 0.5 * (d / sd.clamp_min(1e-6)) ** 2, torch.zeros_like(d))
        return pose, e.sum(-1)

    @property
    def dim(self) -> int:
        return int(self.means.shape[1])

    def select(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B, J-1, 3)`` body pose -> ``(B, D)`` the prior's joints, flattened."""
        check_shape("pose", tuple(pose.shape), (None, self._num_pose, 3))
        return pose[:, self._index].reshape(pose.shape[0], -1)

    def component_energies(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B, K)`` each component's ``0.5 maha + c_k - min c`` (plus the twists' energy)."""
        pose, e_twist = self._untwist(pose)
        x = self.select(pose)
        y = _whitened(x, self.means.to(x.dtype), self.whiten.to(x.dtype))
        return 0.5 * (y * y).sum(-1) + self.const.to(x.dtype) + e_twist[:, None]

    def log_likelihood(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B,)`` the mixture's log density ``log sum_k w_k N(x; mu_k, Sigma_k)`` (nats) of the
        prior's joints of ``pose (B, J-1, 3)``: comparable across GMMs of the same joints, which
        :meth:`energy` (shifted to be >= 0, and the best component only) is not."""
        return torch.logsumexp(-(self.component_energies(pose) + self._const_min), dim=-1)

    def energy(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B,)`` SMPLify's GMM energy (>= 0) of ``pose (B, J-1, 3)`` axis-angle, radians."""
        check_shape("pose", tuple(pose.shape), (None, self._num_pose, 3))
        if self._index_t is None or self._index_t.device != pose.device:
            self._index_t = torch.tensor(self._index, dtype=torch.long, device=pose.device)
        pose, e_twist = self._untwist(pose)
        e = _MinComponentEnergy.apply(pose, self._index_t, self.means.to(pose.dtype),
                                      self.whiten.to(pose.dtype), self.const.to(pose.dtype))
        return e + e_twist if self._twist_cols else e

    forward = energy

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``(n, J-1, 3)`` poses drawn from the mixture (other joints zero; untwisted joints: the
        mixture's swing turned by a twist drawn from their Gaussian, its mean where it has none)."""
        comp = torch.multinomial(self.weights.cpu(), n, replacement=True, generator=generator)
        eps = torch.randn(n, self.dim, generator=generator).to(self.means)
        comp = comp.to(self.means.device)
        x = self.means[comp] + torch.einsum("nij,nj->ni", self.sample_chol[comp], eps)
        pose = torch.zeros(n, self._num_pose, 3, dtype=x.dtype, device=x.device)
        pose[:, self._index] = x.reshape(n, -1, 3)
        if self._twist_cols:  # the mixture drew the swing; draw the twist from its Gaussian
            eps = torch.randn(n, len(self._twist_cols), generator=generator).to(x)
            twist = self.twist_mean + eps * self.twist_sd
            cols = self._twist_cols
            swing = swing_twist(pose[:, cols], self.twist_axes)[0]
            pose[:, cols] = compose_twist(swing, twist, self.twist_axes)
        return pose

    def save(self, path: str | Path, **meta) -> Path:
        """Write the means, covariances, weights and joint names to an ``.npz`` (atomically)."""
        chol = self.sample_chol.double().numpy()
        arrays = {"means": self.means.double().numpy(), "covars": chol @ chol.transpose(0, 2, 1),
                  "weights": self.weights.double().numpy(),
                  "joint_names": np.asarray(self.prior_joints)}
        if self.untwisted:
            arrays.update({"untwisted_joints": np.asarray(self.untwisted),
                           "twist_axes": self.twist_axes.double().numpy(),
                           "twist_mean": self.twist_mean.double().numpy(),
                           "twist_sd": self.twist_sd.double().numpy()})
        arrays.update({k: np.asarray(v) for k, v in meta.items()})
        # keep float32 (not float16): covariances are ill-conditioned
        return _save_npz32(path, arrays)

    @classmethod
    def load(cls, path: str | Path, pose_joint_names=None) -> "GMMPosePrior":
        """Load our ``.npz``; ``pose_joint_names`` default: anny cmu_mb's 30 non-root bones."""
        from smplify.priors.mocap import CMU_MB_BONES

        path = Path(path)
        try:
            with np.load(path) as z:
                means, covars, weights = z["means"], z["covars"], z["weights"]
                joints = tuple(str(s) for s in z["joint_names"])
                twist = {}
                if "untwisted_joints" in z.files:
                    twist = {"untwisted": tuple(str(s) for s in z["untwisted_joints"]),
                             "twist_axes": z["twist_axes"], "twist_mean": z["twist_mean"],
                             "twist_sd": z["twist_sd"]}
        except (OSError, KeyError, ValueError) as exc:
            raise ModelFileError(f"{path}: not a GMM prior file ({exc}); rebuild it with "
                                 "`python -m smplify.priors train gmm`") from exc
        names = pose_joint_names if pose_joint_names is not None else CMU_MB_BONES[1:]
        return cls(means, covars, weights, joints, names, **twist)


def _save_npz32(path, arrays) -> Path:
    """Write ``arrays`` to ``path`` atomically, float arrays as float32 (compressed npz)."""
    from smplify.util.atomic import atomic_save_npz

    return atomic_save_npz(path, {k: (v.astype(np.float32) if v.dtype.kind == "f" else v)
                                  for k, v in arrays.items()})


# ---------------------------------------------------------------- EM


def _log_gauss(X: torch.Tensor, means: torch.Tensor, covars: torch.Tensor) -> torch.Tensor:
    """``(N, K)`` log N(x; mu_k, Sigma_k) (torch float64, so torch's thread setting applies)."""
    d = X.shape[1]
    L = torch.linalg.cholesky(covars)
    diff = (X[None] - means[:, None]).transpose(1, 2)  # (K, D, N)
    z = torch.linalg.solve_triangular(L, diff, upper=False)
    logdet = 2.0 * torch.log(torch.diagonal(L, dim1=1, dim2=2)).sum(-1)
    return (-0.5 * (z * z).sum(1) - 0.5 * logdet[:, None] - 0.5 * d * np.log(2 * np.pi)).T


def fit_gmm(X: np.ndarray, k: int = 8, *, iters: int = 200, reg: float = 1e-3, tol: float = 1e-4,
            seed: int = 0, verbose: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Fit a full-covariance GMM to ``X (N, D)`` by EM.

    k-means++ seeding and 10 Lloyd steps, then EM until the mean log-likelihood improves by less
    than ``tol``; ``reg`` (data units^2) is added to each covariance's diagonal.

    Returns:
        ``means (K, D)``, ``covars (K, D, D)``, ``weights (K,)``, final mean log-likelihood.
    """
    rng = np.random.default_rng(seed)
    Xn = np.asarray(X, dtype=np.float64)
    n, d = Xn.shape
    centers = [Xn[rng.integers(n)]]
    d2 = ((Xn - centers[0]) ** 2).sum(1)
    for _ in range(1, k):
        centers.append(Xn[rng.choice(n, p=d2 / d2.sum())])
        d2 = np.minimum(d2, ((Xn - centers[-1]) ** 2).sum(1))
    X = torch.from_numpy(Xn)
    C = torch.from_numpy(np.stack(centers))
    for _ in range(10):
        lab = torch.cdist(X, C).argmin(1)
        C = torch.stack([X[lab == j].mean(0) if bool((lab == j).any()) else C[j] for j in range(k)])
    resp = torch.nn.functional.one_hot(lab, k).double()
    eye = torch.eye(d, dtype=torch.float64) * reg
    prev, mean_ll = -np.inf, -np.inf
    for it in range(iters):
        nk = resp.sum(0) + 1e-10
        weights = nk / n
        means = (resp.T @ X) / nk[:, None]
        diff = X[None] - means[:, None]  # (K, N, D)
        covars = torch.bmm((diff * resp.T[..., None]).transpose(1, 2), diff) / nk[:, None, None] + eye
        logp = _log_gauss(X, means, covars) + torch.log(weights)
        ll = torch.logsumexp(logp, dim=1)
        resp = torch.exp(logp - ll[:, None])
        mean_ll = float(ll.mean())
        if verbose and (it % 25 == 0):
            print(f"   EM {it:3d}: mean log-likelihood {mean_ll:.3f}", flush=True)
        if mean_ll - prev < tol:
            break
        prev = mean_ll
    if verbose:
        print(f"   EM stopped after {it + 1} iterations: mean log-likelihood {mean_ll:.3f}")
    return means.numpy(), covars.numpy(), weights.numpy(), mean_ll


# ---------------------------------------------------------------- SMPLify's gmm_08.pkl


class _NumpyOnlyUnpickler(pickle.Unpickler):
    """Builds numpy arrays, dtypes and plain containers; refuses every other global."""

    _ALLOWED = {
        ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
        ("numpy", "ndarray"), ("numpy", "dtype"), ("copy_reg", "_reconstructor"),
        ("copyreg", "_reconstructor"), ("__builtin__", "object"), ("builtins", "object"),
        ("_codecs", "encode"),  # how protocol-2 pickles written by Python 3 store bytes
    }

    def find_class(self, module, name):
        if (module, name) in self._ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name}")


def load_smplify_gmm(path: str | Path, pose_joint_names=None) -> GMMPosePrior:
    """SMPLify's official ``gmm_08.pkl`` as a :class:`GMMPosePrior` over SMPL joints 1..23.

    ``pose_joint_names`` defaults to SMPL's 23 non-root joints (the SMPL adapter's pose columns).
    Raises :class:`ModelFileError` for anything but a pickle of numpy arrays with those keys.
    """
    from smplify.priors.retarget import SMPL_JOINTS

    path = Path(path)
    try:
        raw = path.read_bytes()
        data = _NumpyOnlyUnpickler(io.BytesIO(raw), encoding="latin1").load()
        means, covars, weights = (np.asarray(data[k], dtype=np.float64)
                                  for k in ("means", "covars", "weights"))
    except (OSError, pickle.UnpicklingError, KeyError, TypeError, EOFError, ValueError) as exc:
        raise ModelFileError(f"{path}: not SMPLify's gmm_08.pkl ({exc}); download it from the "
                             "SMPLify site and pass its path") from exc
    if means.shape[1] != 69:
        raise ModelFileError(f"{path}: means have shape {means.shape}, expected (K, 69)")
    names = pose_joint_names if pose_joint_names is not None else SMPL_JOINTS[1:]
    return GMMPosePrior(means, covars, weights, SMPL_JOINTS[1:], names)


# ---------------------------------------------------------------- training step


def gmm_figures(prior: GMMPosePrior, pose: np.ndarray, seed: int = 0, deg: float = 30.0) -> dict:
    """Held-out figures: energies of ``pose`` vs the same poses with ``deg`` noise per joint."""
    from smplify.priors.pose_prior import add_rotation_noise

    g = torch.Generator().manual_seed(seed)
    p = torch.as_tensor(pose, dtype=torch.float32)
    noisy = add_rotation_noise(p, deg, prior._index, generator=g)
    with torch.no_grad():
        e0, e1 = prior.energy(p).numpy(), prior.energy(noisy).numpy()
    thr = np.percentile(e0, 95)
    return {"test_frames": len(e0), "energy_test_mean": round(float(e0.mean()), 2),
            "energy_test_median": round(float(np.median(e0)), 2),
            f"energy_noisy{deg:.0f}_mean": round(float(e1.mean()), 2),
            f"energy_noisy{deg:.0f}_median": round(float(np.median(e1)), 2),
            "noisy_above_test_p95": round(float((e1 > thr).mean()), 4)}


def bone_axes(body, joints) -> np.ndarray:
    """``(n, 3)`` unit rest directions (head to tail, model frame, default shape) of ``joints``:
    the ``y`` axes of :meth:`smplify.body.anny_model.AnnyBody.rest_bone_frames`."""
    frames = body.rest_bone_frames(body.zero_params(1)["shape"])[0]
    names = list(body.joint_names)
    return frames[[names.index(j) for j in joints], :, 1].double().numpy()


def train_gmm(ctx, *, k: int = 16, reg: float = 1e-3, untwisted=(), twist_sd_scale: float = 1.0) -> dict:
    """Fit on the train split (plus its left/right mirror) and write ``gmm_cmu_mb_v1.npz``.

    ``untwisted`` joints are modelled by their swing; their twist gets a Gaussian of the training
    twists' circular mean and ``twist_sd_scale`` times their sd (0: no twist term)."""
    from smplify.priors.corpus import load_corpus
    from smplify.priors.mocap import CMU_MB_BONES
    from smplify.priors.pose_prior import mirror_pose

    corpus = ctx.data_file("corpus_anny_v1.npz")
    train = load_corpus("train", path=corpus)
    train = np.concatenate([train, mirror_pose(train, CMU_MB_BONES[1:])])
    idx = joint_indices(PRIOR_JOINTS_CMU_MB, CMU_MB_BONES[1:])
    twist = {}
    if untwisted:
        from smplify.body.registry import load_body_model

        axes = bone_axes(load_body_model("anny"), untwisted)
        cols = joint_indices(untwisted, CMU_MB_BONES[1:])
        sw, tw = swing_twist(torch.from_numpy(train[:, cols]).double(), torch.from_numpy(axes))
        train = train.copy()
        train[:, cols] = sw.numpy()
        tw = tw.numpy()
        mean = np.angle(np.exp(1j * tw).mean(0))
        sd = np.sqrt((np.angle(np.exp(1j * (tw - mean))) ** 2).mean(0))
        twist = {"untwisted": tuple(untwisted), "twist_axes": axes, "twist_mean": mean,
                 "twist_sd": sd * twist_sd_scale}
    X = train[:, idx].reshape(len(train), -1)
    t0 = time.perf_counter()
    means, covars, weights, ll = fit_gmm(X, k, reg=reg, seed=ctx.seed, verbose=ctx.verbose)
    prior = GMMPosePrior(means, covars, weights, PRIOR_JOINTS_CMU_MB, CMU_MB_BONES[1:], **twist)
    prior.save(ctx.out_dir / GMM_FILE, reg=reg, train_frames=len(X), version=1)
    prior = GMMPosePrior.load(ctx.out_dir / GMM_FILE)
    figs = {"train_frames": len(X), "fit_seconds": round(time.perf_counter() - t0, 1),
            "train_mean_loglik": round(ll, 2)}
    figs.update(gmm_figures(prior, load_corpus("test", path=corpus), seed=ctx.seed))
    return figs
