"""Gravity prior: segments against the world's up, the camera's pitch and roll marginalised."""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from smplify.errors import ConfigError
from smplify.priors.gravity import (GRAVITY_FILE, SEGMENTS, GravityPrior, corpus_cosines, fit_kappa,
                                    segment_directions, segment_matrix)

# a stick figure in camera coordinates (OpenCV: y down), metres: joints of a tiny SMPL-like rig
NAMES = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "neck")


def _standing(lean_deg: float = 0.0, thigh_deg: float = 0.0) -> torch.Tensor:
    """``(1, 8, 3)``: upright, torso leaning ``lean_deg`` towards the camera (-z), thighs
    swung ``thigh_deg`` forwards (knees towards the camera), 5 m away."""
    a, t = math.radians(lean_deg), math.radians(thigh_deg)
    hips = {"left_hip": (0.1, 0.0), "right_hip": (-0.1, 0.0)}
    j = {"pelvis": (0.0, 0.0, 5.0)}
    for n, (x, _) in hips.items():
        side = n.split("_")[0]
        j[n] = (x, 0.0, 5.0)
        knee = (x, 0.45 * math.cos(t), 5.0 - 0.45 * math.sin(t))
        j[f"{side}_knee"] = knee
        j[f"{side}_ankle"] = (x, knee[1] + 0.45, knee[2])
    j["neck"] = (0.0, -0.5 * math.cos(a), 5.0 - 0.5 * math.sin(a))
    return torch.tensor([[j[n] for n in NAMES]], dtype=torch.float32)


def _reference_energy(p: GravityPrior, joints: torch.Tensor) -> torch.Tensor:
    """The prior's energy in plain autograd operations: the oracle of its one-node gradient."""
    d = segment_directions(p.C, joints)
    s = torch.einsum("bsc,gc->bsg", d, p.up.to(joints.dtype)) - 1.0
    s = torch.einsum("s,bsg->bg", p.kappa.to(joints.dtype), s) + p.logpi.to(joints.dtype)
    return -torch.logsumexp(s, -1) - p.e0.to(joints.dtype)


@pytest.fixture(scope="module")
def prior():
    return GravityPrior(NAMES, [12.0, 5.0, 5.0, 7.0, 7.0], sharpness=4.0)


def test_segment_matrix_picks_the_rig():
    C = segment_matrix(NAMES)
    assert C.shape == (5, 8)
    seg = C @ _standing()[0]
    # torso points up (-y), thighs and shins too (lower end -> upper end)
    assert torch.allclose(torch.nn.functional.normalize(seg, dim=-1), torch.tensor([0.0, -1.0, 0.0]).expand(5, 3))
    with pytest.raises(ConfigError, match="gravity"):
        segment_matrix(["a", "b", "c"])


def test_upright_is_cheapest_and_energy_is_non_negative(prior):
    e0 = prior(_standing())
    assert abs(float(e0)) < 1e-5
    for lean, thigh in ((20, 0), (-20, 0), (0, 25), (20, 25)):
        assert float(prior(_standing(lean, thigh))) > 1.0
    # small random tilts never go below the upright body's 0 by more than the grid's ripple
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = _standing(*rng.normal(0, 3, 2)) + torch.as_tensor(rng.normal(0, 0.01, (1, 8, 3)), dtype=torch.float32)
        assert float(prior(x)) > -0.01


def test_a_camera_pitch_costs_less_than_the_same_tilt_of_the_torso_alone(prior):
    """A body pitched as a whole is a camera looking down at it; a torso tilted alone is a lean."""
    body = _standing()
    R = roma.rotvec_to_rotmat(torch.tensor([math.radians(25.0), 0.0, 0.0]))
    centre = body[0, 0]
    pitched = (body - centre) @ R.T + centre
    assert float(prior(pitched)) < float(prior(_standing(25.0, 0.0))) - 1.0
    pitch, roll = prior.camera_pitch_roll(pitched)[0].tolist()
    # the posterior's mode: the pitch prior (sd 15) shrinks the likelihood's 25 degrees (sd ~5)
    assert 20.0 <= abs(pitch) <= 25.0 and abs(roll) <= 1.25
    # the same tilt sideways is a camera roll, which the prior allows less than a pitch
    Rs = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, math.radians(25.0)]))
    assert float(prior((body - centre) @ Rs.T + centre)) > float(prior(pitched)) + 1.0


def test_invariant_to_heading_and_translation():
    """Under a level camera the up direction is known: turning the body about it changes nothing."""
    prior = GravityPrior(NAMES, [12.0, 5.0, 5.0, 7.0, 7.0], sharpness=4.0, pitch_sd_deg=0.0, roll_sd_deg=0.0)
    body = _standing(10.0, 20.0)
    e = prior(body)
    assert float(e) > 1.0
    for yaw in (30.0, 90.0, 200.0):
        R = roma.rotvec_to_rotmat(torch.tensor([0.0, math.radians(yaw), 0.0]))
        c = body[0, 0]
        turned = (body - c) @ R.T + c + torch.tensor([1.0, -0.3, 2.0])
        assert torch.allclose(prior(turned), e, atol=1e-4)


def test_gradient_matches_autograd_and_finite_differences(prior):
    p64 = GravityPrior(NAMES, [12.0, 5.0, 5.0, 7.0, 7.0], sharpness=4.0).double()
    rng = np.random.default_rng(1)
    x = torch.cat([_standing(12.0, 18.0), _standing(-30.0, 60.0), _standing()]).double()
    x = (x + torch.as_tensor(rng.normal(0, 0.02, x.shape))).requires_grad_(True)
    assert torch.autograd.gradcheck(p64, (x,))
    w = torch.tensor([1.0, -0.5, 2.0], dtype=torch.float64)
    g_node, = torch.autograd.grad((p64(x) * w).sum(), x)
    g_ref, = torch.autograd.grad((_reference_energy(p64, x) * w).sum(), x)
    assert torch.allclose(p64(x), _reference_energy(p64, x), atol=1e-12)
    assert torch.allclose(g_node, g_ref, atol=1e-10)
    x32 = _standing(12.0, 18.0).requires_grad_(True)
    prior(x32).sum().backward()
    assert torch.isfinite(x32.grad).all()


def test_level_camera_options(prior):
    fixed = GravityPrior(NAMES, [12.0, 5.0, 5.0, 7.0, 7.0], sharpness=4.0, pitch_sd_deg=0.0, roll_sd_deg=0.0)
    assert fixed.up.shape == (1, 3)
    # with the camera held level, a pitched body costs as much as the lean it looks like
    R = roma.rotvec_to_rotmat(torch.tensor([math.radians(15.0), 0.0, 0.0]))
    body = _standing()
    pitched = (body - body[0, 0]) @ R.T + body[0, 0]
    assert float(fixed(pitched)) > float(prior(pitched)) + 1.0
    with pytest.raises(ConfigError):
        GravityPrior(NAMES, [1.0, 1.0, 1.0, 1.0, -1.0])
    with pytest.raises(ConfigError):
        GravityPrior(NAMES, [1.0] * 5, pitch_sd_deg=-1.0)


def test_fit_kappa_is_the_vmf_maximum_likelihood():
    rng = np.random.default_rng(0)
    for kappa in (2.0, 8.0, 30.0):
        # sample cos theta of a vMF on the sphere about +z: inverse CDF of exp(k (c - 1))
        u = rng.uniform(size=200_000)
        c = 1.0 + np.log(u + (1.0 - u) * np.exp(-2.0 * kappa)) / kappa
        assert fit_kappa(float(c.mean())) == pytest.approx(kappa, rel=0.02)
    with pytest.raises(ValueError):
        fit_kappa(1.0)


def test_shipped_file_matches_the_corpus():
    """The shipped concentrations are those the train step derives from the shipped corpus."""
    from smplify.body.registry import load_body_model
    from smplify.priors.corpus import DATA_DIR, load_corpus

    with np.load(DATA_DIR / GRAVITY_FILE) as z:
        kappa = z["kappa"]
        assert tuple(str(s) for s in z["segments"]) == SEGMENTS
    assert kappa[1] == kappa[2] and kappa[3] == kappa[4]  # left and right pooled
    body = load_body_model("anny")
    pose, go = load_corpus("train", with_global=True)
    cos = corpus_cosines(body, pose[::5], go[::5])
    assert fit_kappa(float(cos[:, 0].mean())) == pytest.approx(float(kappa[0]), rel=0.05)
    assert fit_kappa(float(cos[:, 1:3].mean())) == pytest.approx(float(kappa[1]), rel=0.05)
    prior = GravityPrior.load(body.joint_names)
    out = body(**body.zero_params(2))
    # anny's rest pose stands along the model's +y; turned into the camera frame (+y up -> -y,
    # a half turn about x) it is nearly free, and upside down (unturned) it is expensive
    flip = roma.rotvec_to_rotmat(torch.tensor([math.pi, 0.0, 0.0]))
    assert float(prior(out.joints @ flip.T).max()) < 0.5 < float(prior(out.joints).min())
