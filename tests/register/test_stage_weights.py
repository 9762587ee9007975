"""The registration's per-stage landmark weights and the shape's optimiser scale."""

import types

import pytest
import torch

from smplify.errors import ConfigError
from smplify.fitting.blocks import block_scales
from smplify.fitting.config import FitConfig, OptimizerConfig
from smplify.fitting.problem import FitProblem
from smplify.register.config import RegisterConfig, ScanStage
from smplify.register.scan_problem import FACE_LANDMARKS, LANDMARK_LAYOUT, with_round


def _problem(B=2, K=33):
    base = torch.rand(B, K) + 0.5
    data = {"scan_points": torch.zeros(B, 10, 3), "scan_model_index": torch.zeros(B, 5, dtype=torch.long),
            "scan_landmark_weight": base.clone(), "scan_landmark_base": base}
    init = {"pose": torch.zeros(B, 30, 3), "shape": torch.zeros(B, 15), "global_orient": torch.zeros(B, 3),
            "transl": torch.zeros(B, 3)}
    return FitProblem(LANDMARK_LAYOUT, data, init), base


def test_face_landmarks_scale_only_the_face_points_and_never_compound():
    prob, base = _problem()
    st = ScanStage("s", ("pose",), sigma_cm=1.0, rounds=1, iters=1, face_landmarks=0.2)
    once = with_round(prob, st)
    twice = with_round(once, st)  # a second round starts from the base weights, not the scaled ones
    for p in (once, twice):
        w = p.data["scan_landmark_weight"]
        assert torch.allclose(w[:, FACE_LANDMARKS], 0.2 * base[:, FACE_LANDMARKS])
        assert torch.equal(w[:, 11:], base[:, 11:])
    full = with_round(twice, ScanStage("t", ("pose",), sigma_cm=1.0, rounds=1, iters=1))
    assert torch.equal(full.data["scan_landmark_weight"], base)


def test_face_landmarks_out_of_range_is_refused():
    with pytest.raises(ConfigError, match="face_landmarks"):
        ScanStage("s", ("pose",), sigma_cm=1.0, rounds=1, iters=1, face_landmarks=1.5)


def test_shape_scale_is_a_block_scale_for_registration_only():
    body = types.SimpleNamespace(shape_names=("a", "b", "c"), joint_names=("root", "j1"))
    assert "shape" not in block_scales(body, FitConfig())          # image fits: unchanged
    reg = RegisterConfig()
    assert reg.optimizer.shape_scale > 1
    s = block_scales(body, types.SimpleNamespace(optimizer=reg.optimizer))["shape"]
    assert torch.equal(s, torch.full((3,), reg.optimizer.shape_scale))
    with pytest.raises(ConfigError, match="shape_scale"):
        OptimizerConfig(shape_scale=0.0)


def test_scaled_shape_maps_back_to_its_value():
    from smplify.body import load_body_model
    from smplify.fitting.core import _Params
    from smplify.fitting.terms import build_priors

    body = load_body_model("anny")
    prob, _ = _problem(B=1)
    shape = body.shape_default.float()[None].clone()
    shape[0, 8] = 0.4
    prob = prob.with_init({**prob.init, "shape": shape})
    cfg = FitConfig(optimizer=OptimizerConfig(shape_scale=4.0))
    P = _Params(body, prob, build_priors(body, cfg.priors), False, (), cfg)
    P1 = _Params(body, prob, build_priors(body, cfg.priors), False, (), FitConfig())
    assert torch.allclose(P.raw["shape"] * 4.0, P1.raw["shape"])    # the optimiser sees value / 4
    _, p, _ = P.model(P.pack(("shape",)), ("shape",), torch.zeros(1, dtype=torch.long))
    assert torch.allclose(p["shape"], shape, atol=1e-4)
