"""GMM pose prior: EM, the SMPLify energy, the shipped weights and the gmm_08.pkl loader."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from smplify.errors import ConfigError, ModelFileError, ShapeError
from smplify.priors.gmm import GMMPosePrior, fit_gmm, load_smplify_gmm
from smplify.priors.mocap import CMU_MB_BONES
from smplify.priors.load_prior import load_pose_prior
from smplify.priors.pose_prior import PRIOR_JOINTS_CMU_MB

DATA = Path(__file__).resolve().parents[2] / "priors" / "data"


def _small_gmm(dtype=torch.float32):
    rng = np.random.default_rng(0)
    means = rng.normal(size=(3, 6)) * 0.3
    A = rng.normal(size=(3, 6, 6)) * 0.2
    covars = A @ A.transpose(0, 2, 1) + 0.05 * np.eye(6)
    g = GMMPosePrior(means, covars, [0.5, 0.3, 0.2], ("a", "b"), ("x", "a", "b"))
    return g.to(dtype), means


def test_em_recovers_two_clusters():
    rng = np.random.default_rng(1)
    X = np.concatenate([rng.normal(-2, 0.3, size=(600, 3)), rng.normal(2, 0.6, size=(400, 3))])
    means, covars, weights, _ = fit_gmm(X, 2, reg=1e-6, verbose=False)
    order = np.argsort(means[:, 0])
    np.testing.assert_allclose(means[order], [[-2] * 3, [2] * 3], atol=0.1)
    np.testing.assert_allclose(weights[order], [0.6, 0.4], atol=0.02)
    np.testing.assert_allclose(np.sqrt(np.diagonal(covars[order], axis1=1, axis2=2)),
                               [[0.3] * 3, [0.6] * 3], atol=0.06)


def test_energy_is_smplify_min_component_and_nonnegative():
    g, means = _small_gmm(torch.float64)
    pose = torch.randn(64, 3, 3, dtype=torch.float64)
    e = g.energy(pose)
    assert e.shape == (64,) and (e >= 0).all()
    ce = g.component_energies(pose)
    np.testing.assert_allclose(e.numpy(), ce.min(1).values.numpy())
    # the mean of the component with the smallest constant has energy exactly 0
    k = int(torch.argmin(g.const))
    at_mean = torch.zeros(1, 3, 3, dtype=torch.float64)
    at_mean[0, 1:] = torch.as_tensor(means[k]).reshape(2, 3)
    assert float(g.energy(at_mean)) == pytest.approx(0.0, abs=1e-9)
    # joint "x" (not in the prior) is ignored
    moved = pose.clone()
    moved[:, 0] += 5.0
    torch.testing.assert_close(g.energy(moved), e)


def test_log_likelihood_is_the_mixture_density():
    from scipy.stats import multivariate_normal

    _, means = _small_gmm(torch.float64)
    rng = np.random.default_rng(2)
    A = rng.normal(size=(3, 6, 6)) * 0.2
    covars = A @ A.transpose(0, 2, 1) + 0.05 * np.eye(6)
    g = GMMPosePrior(means, covars, [0.5, 0.3, 0.2], ("a", "b"), ("x", "a", "b")).double()
    pose = 0.3 * torch.randn(16, 3, 3, dtype=torch.float64)
    x = pose[:, 1:].reshape(16, 6).numpy()
    want = np.log(sum(w * multivariate_normal(m, c).pdf(x) for w, m, c in zip([0.5, 0.3, 0.2], means, covars)))
    np.testing.assert_allclose(g.log_likelihood(pose).numpy(), want, rtol=1e-6)
    # the energy is the best component's, shifted: log p <= -(energy + shift) + log K
    assert (g.log_likelihood(pose) <= -(g.energy(pose) + g._const_min) + np.log(3) + 1e-9).all()


def test_gradcheck_and_extreme_angles():
    g, _ = _small_gmm(torch.float64)
    pose = (0.3 * torch.randn(2, 3, 3, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(g.energy, (pose,))
    big = torch.full((4, 3, 3), 10 * np.pi, requires_grad=True)
    e = _small_gmm()[0].energy(big)
    e.sum().backward()
    assert torch.isfinite(e).all() and torch.isfinite(big.grad).all()
    with pytest.raises(ShapeError):
        g.energy(torch.zeros(2, 4, 3, dtype=torch.float64))


def test_shipped_gmm_separates_noise_and_samples():
    from smplify.priors.corpus import load_corpus
    from smplify.priors.gmm import gmm_figures

    prior = load_pose_prior("gmm", "anny")
    assert prior.prior_joints == PRIOR_JOINTS_CMU_MB and prior.means.shape == (16, 66)
    test = load_corpus("test")[::10]
    figs = gmm_figures(prior, test)
    assert figs["energy_noisy30_mean"] > 5 * figs["energy_test_mean"]
    assert figs["noisy_above_test_p95"] > 0.95
    s = prior.sample(200, generator=torch.Generator().manual_seed(0))
    assert s.shape == (200, 30, 3)
    assert float(prior.energy(s).median()) < float(prior.energy(torch.as_tensor(test)).mean()) * 3
    # joints are picked by name: a permuted pose tensor gives the same energies
    perm = np.random.default_rng(0).permutation(30)
    names = [CMU_MB_BONES[1:][i] for i in perm]
    p2 = load_pose_prior("gmm", "anny", pose_joint_names=names)
    x = torch.as_tensor(test[:8])
    torch.testing.assert_close(p2.energy(x[:, perm]), prior.energy(x))


def test_smplify_pickle_loader(tmp_path):
    rng = np.random.default_rng(0)
    A = rng.normal(size=(8, 69, 69)) * 0.05
    data = {"means": rng.normal(size=(8, 69)) * 0.1,
            "covars": A @ A.transpose(0, 2, 1) + 0.01 * np.eye(69), "weights": np.full(8, 1 / 8)}
    p = tmp_path / "gmm_08.pkl"
    p.write_bytes(pickle.dumps(data, protocol=2))
    g = load_smplify_gmm(p)
    assert g.prior_joints[0] == "left_hip" and len(g.prior_joints) == 23
    e = g.energy(torch.zeros(3, 23, 3))
    assert e.shape == (3,) and torch.isfinite(e).all()
    assert load_pose_prior("gmm", "smpl", path=p).dim == 69

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    bad = tmp_path / "evil.pkl"
    bad.write_bytes(pickle.dumps({"means": Evil()}))
    with pytest.raises(ModelFileError, match="evil.pkl"):
        load_smplify_gmm(bad)


def test_load_pose_prior_errors(tmp_path):
    with pytest.raises(ConfigError):
        load_pose_prior("flow")
    with pytest.raises(ConfigError):
        load_pose_prior("gmm", "smplx")
    with pytest.raises(ModelFileError):
        load_pose_prior("gmm", path=tmp_path / "nope.npz")


def test_save_load_round_trip(tmp_path):
    g, _ = _small_gmm()
    p = g.save(tmp_path / "g.npz", epochs=3)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["g.npz"]  # no temporary file left
    with np.load(p) as z:
        assert z["means"].dtype == np.float32 and int(z["epochs"]) == 3
    g2 = GMMPosePrior.load(p, pose_joint_names=("x", "a", "b"))
    pose = torch.randn(4, 3, 3) * 0.3  # joints x, a, b
    torch.testing.assert_close(g2.energy(pose), g.energy(pose), rtol=1e-4, atol=1e-4)


def test_swing_twist_splits_and_recomposes():
    import roma

    from smplify.priors.pose_prior import compose_twist, swing_twist

    g = torch.Generator().manual_seed(0)
    axes = torch.nn.functional.normalize(torch.randn(3, 3, generator=g, dtype=torch.float64), dim=-1)
    rot = roma.random_rotvec((8, 3)).double()
    swing, twist = swing_twist(rot, axes)
    assert (swing * axes).sum(-1).abs().max() < 1e-12          # the swing turns about a perpendicular axis
    assert (twist.abs() <= np.pi + 1e-12).all()
    torch.testing.assert_close(compose_twist(swing, twist, axes), rot)
    # a pure twist of 1.2 rad about the axis: no swing, twist 1.2
    s2, t2 = swing_twist(1.2 * axes[None], axes)
    torch.testing.assert_close(t2, torch.full((1, 3), 1.2, dtype=torch.float64))
    assert s2.abs().max() < 1e-12


def _untwisted_gmm(sd: float):
    rng = np.random.default_rng(0)
    means = rng.normal(size=(3, 6)) * 0.3
    A = rng.normal(size=(3, 6, 6)) * 0.2
    covars = A @ A.transpose(0, 2, 1) + 0.05 * np.eye(6)
    axis = np.array([[0.0, 1.0, 0.0]])
    return GMMPosePrior(means, covars, [0.5, 0.3, 0.2], ("a", "b"), ("x", "a", "b"), untwisted=("a",),
                        twist_axes=axis, twist_mean=[0.2], twist_sd=[sd]).double()


def test_untwisted_joint_leaves_its_twist_to_its_own_gaussian(tmp_path):
    import roma

    from smplify.priors.pose_prior import swing_twist

    pose = 0.4 * torch.randn(16, 3, 3, dtype=torch.float64)
    axis = torch.tensor([[0.0, 1.0, 0.0]], dtype=torch.float64)

    def turned(p, angle):  # joint "a" turned about its bone axis by angle (after its swing)
        out = p.clone()
        R = roma.rotvec_to_rotmat(p[:, 1]) @ roma.rotvec_to_rotmat(angle * axis)
        out[:, 1] = roma.rotmat_to_rotvec(R)
        return out

    free = _untwisted_gmm(0.0)
    torch.testing.assert_close(free.energy(turned(pose, 0.7)), free.energy(pose))
    held = _untwisted_gmm(0.5)
    twist = swing_twist(pose[:, 1:2], axis)[1][:, 0]
    d = torch.remainder(twist - 0.2 + np.pi, 2 * np.pi) - np.pi
    torch.testing.assert_close(held.energy(pose) - free.energy(pose), 0.5 * (d / 0.5) ** 2)
    # differentiable and finite, and the file keeps the split
    p = (0.3 * torch.randn(2, 3, 3, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(held.energy, (p,))
    held.float().save(tmp_path / "g.npz")
    back = GMMPosePrior.load(tmp_path / "g.npz", pose_joint_names=("x", "a", "b")).double()
    assert back.untwisted == ("a",)
    torch.testing.assert_close(back.energy(pose), held.double().energy(pose), rtol=1e-4, atol=1e-4)
    # samples: the twist follows its Gaussian
    s = back.sample(4000, generator=torch.Generator().manual_seed(1)).double()
    tw = swing_twist(s[:, 1:2], axis)[1][:, 0]
    assert abs(float(tw.mean()) - 0.2) < 0.05 and abs(float(tw.std()) - 0.5) < 0.05
