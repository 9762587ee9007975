"""VAE pose prior: shapes, differentiability, extreme inputs, shipped weights, round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from smplify.errors import ModelFileError, ShapeError
from smplify.priors.load_prior import load_pose_prior
from smplify.priors.vae import VAEPosePrior


def _tiny(dtype=torch.float64):
    torch.manual_seed(0)
    return VAEPosePrior(("a", "b"), ("x", "a", "b"), latent=2, hidden=8).to(dtype).eval()


def test_shapes_and_names():
    m = _tiny(torch.float32)
    pose = torch.randn(5, 3, 3)
    mu, logvar = m.encode(pose)
    assert mu.shape == logvar.shape == (5, 2)
    out = m.decode(mu)
    assert out.shape == (5, 3, 3) and (out[:, 0] == 0).all()  # "x" is not modelled
    assert m.energy(pose).shape == (5,) and m.latent_energy(mu).shape == (5,)
    assert m.sample(4).shape == (4, 3, 3)
    with pytest.raises(ShapeError):
        m.energy(torch.zeros(2, 2, 3))
    with pytest.raises(ShapeError):
        m.decode(torch.zeros(2, 3))


def test_gradcheck_energy_and_decode():
    m = _tiny()
    pose = (0.5 * torch.randn(2, 3, 3, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(m.energy, (pose,))
    z = torch.randn(2, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda z: m.decode(z)[:, 1:], (z,))


def test_extreme_angles_finite():
    m = load_pose_prior("vae", "anny")
    for val in (0.0, 10 * np.pi, -1e3):
        pose = torch.full((3, 30, 3), val, requires_grad=True)
        e = m.energy(pose)
        e.sum().backward()
        assert torch.isfinite(e).all() and torch.isfinite(pose.grad).all(), val
    z = torch.full((2, 32), 50.0, requires_grad=True)
    p = m.decode(z)
    p.sum().backward()
    assert torch.isfinite(p).all() and torch.isfinite(z.grad).all()


def test_shipped_vae_separates_noise():
    from smplify.priors.corpus import load_corpus
    from smplify.priors.vae import vae_figures

    m = load_pose_prior("vae", "anny")
    figs = vae_figures(m, load_corpus("test")[::10])
    assert figs["rec_err_deg_test"] < 10.0
    assert figs["rec_err_deg_noisy30"] > 2 * figs["rec_err_deg_test"]
    assert figs["energy_noisy30_mean"] > 3 * figs["energy_test_mean"]


def test_save_load_round_trip(tmp_path):
    m = _tiny(torch.float32)
    p = m.save(tmp_path / "v.pt", epochs=1)
    m2 = VAEPosePrior.load(p, pose_joint_names=("x", "a", "b"))
    pose = torch.randn(4, 3, 3)
    torch.testing.assert_close(m2.energy(pose), m.energy(pose))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ModelFileError, match="bad.pt"):
        VAEPosePrior.load(tmp_path / "bad.pt")


def test_save_leaves_no_temporary_file(tmp_path):
    _tiny(torch.float32).save(tmp_path / "v.pt")
    assert [x.name for x in tmp_path.iterdir()] == ["v.pt"]
