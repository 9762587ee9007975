"""The objective as registered terms: a contributor's term added without touching the fitter,
weights validated against the registry, per-problem data rows, vertices only when needed."""

import numpy as np
import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.errors import ConfigError
from smplify.fitting.config import FitConfig, HypothesesConfig, PriorConfig, StageConfig, apply_overrides
from smplify.fitting.core import stage_energy
from smplify.fitting.fitter import fit_people
from smplify.fitting.init import yaw_rotvec
from smplify.fitting.model_cache import per_model
from smplify.fitting.objective import Term, build_priors, register, term_names, unregister
from smplify.fitting.problem import prepare_problem
from smplify.keypoints import Keypoints2D


class WristsAboveHips(Term):
    """The contributor guide's example: keep the wrists no lower than the hips (in the image's
    vertical: camera ``+y`` points down), ``weight * sum (100 * max(0, y_wrist - y_hips))^2``
    (centimetres, squared)."""

    name = "wrists_above_hips"

    def __init__(self, wrists=(), hips=()):
        self.wrists, self.hips = list(wrists), list(hips)

    def build(self, body, cfg):
        idx = body.joint_names.index
        return WristsAboveHips([idx("LeftHand"), idx("RightHand")], [idx("LeftUpLeg"), idx("RightUpLeg")]), "on"

    def energy(self, ev, weight):
        y = ev.out.joints[..., 1]                                     # (B, J), metres
        below = y[:, self.wrists] - y[:, self.hips].mean(1, keepdim=True)
        return weight * (100.0 * torch.relu(below)).pow(2).sum(-1)


@pytest.fixture
def wrists_term():
    register(WristsAboveHips())
    yield
    unregister("wrists_above_hips")


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


FAST = FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False), hypotheses=HypothesesConfig((0.0,)))


def _person(body):
    """COCO-17 keypoints of a body bent forward at the hips, arms hanging to below the knees'
    height of a standing person: the wrists 20 cm below the hips."""
    import roma

    idx = body.joint_names.index
    pose = torch.zeros(1, body.num_pose_joints, 3)
    for j, a in (("LeftUpLeg", -1.3), ("RightUpLeg", -1.3), ("LeftArm", -1.3), ("RightArm", -1.3)):
        pose[0, idx(j) - 1, 0] = a
    p = body.zero_params(1)
    p["pose"] = pose
    p["global_orient"] = roma.rotmat_to_rotvec(roma.rotvec_to_rotmat(yaw_rotvec(torch.tensor([0.5])))
                                               @ roma.rotvec_to_rotmat(torch.tensor([[1.3, 0.0, 0.0]])))
    p["transl"] = torch.tensor([[0.0, 0.1, 4.0]])
    cam = Camera.from_fov(800, 1000, 55.0)
    with torch.no_grad():
        xy = project_points(body(**p, layout="coco17").keypoints, cam.K_tensor())[0].numpy()
    return cam, Keypoints2D("coco17", xy, np.ones(17, np.float32))


def _wrist_height(body, fit):
    """Wrists' mean height above the hips' (metres, the image's up)."""
    with torch.no_grad():
        j = body(**{k: torch.as_tensor(v)[None] for k, v in fit.params().items()}).joints[0]
    idx = body.joint_names.index
    hips = j[[idx("LeftUpLeg"), idx("RightUpLeg")], 1].mean()
    return float(hips - j[[idx("LeftHand"), idx("RightHand")], 1].mean())


def test_a_registered_term_changes_the_fit_without_touching_the_fitter(body, wrists_term):
    cam, kp = _person(body)
    plain = fit_people(body, [kp], cam, FAST).people[0]
    stages = tuple(s.with_weights(wrists_above_hips=10.0) for s in FAST.stages)
    raised = fit_people(body, [kp], cam, FAST.replace(stages=stages)).people[0]
    assert plain.ok and raised.ok
    assert _wrist_height(body, plain) < -0.15          # as seen: the wrists 20 cm below the hips
    assert _wrist_height(body, raised) > -0.05         # the term lifts them to about the hips' height
    assert build_priors(body, FAST.priors).status["wrists_above_hips"] == "on"


def test_weights_name_registered_terms_with_a_suggestion(wrists_term):
    with pytest.raises(ConfigError, match="did you mean 'wrists_above_hips'"):
        StageConfig("s", weights={"wrist_above_hips": 1.0})
    with pytest.raises(ConfigError, match="did you mean 'pose_prior'"):
        apply_overrides(FitConfig(), ["stages.0.weights.pose_priors=2"])
    with pytest.raises(ConfigError, match="must be a number >= 0"):
        StageConfig("s", weights={"gravity": -1.0})
    s = StageConfig("s", weights={"gravity": 2.0})
    assert s.weights["reprojection"] == 1.0 and s.weights["gravity"] == 2.0   # defaults kept
    assert apply_overrides(FitConfig(), ["stages.3.weights.pose_prior=0.5"]).stages[3].weights["pose_prior"] == 0.5
    assert hash(FitConfig()) == hash(FitConfig())
    unregister("wrists_above_hips")
    assert "wrists_above_hips" not in term_names()
    with pytest.raises(ConfigError, match="unknown energy term"):
        StageConfig("s", weights={"wrists_above_hips": 1.0})


class _Probe(Term):
    """Records what it was shown; needs a data row ``floor (B,)`` and, if asked, the vertices."""

    name = "probe"
    seen: list = []

    def __init__(self, needs=frozenset({"floor"})):
        self.needs = needs

    def energy(self, ev, weight):
        _Probe.seen.append((ev.out.vertices, ev.data["floor"]))
        return weight * ev.data["floor"]


def test_problem_data_rows_reach_a_term_and_the_mesh_only_when_needed(body):
    cam, kp = _person(body)
    cfg = FitConfig()
    prob = prepare_problem(body, [kp, kp], [cam, cam], cfg, "coco17", (0.0, 90.0))
    priors = build_priors(body, cfg.priors)
    last = cfg.stages[-1]
    base = stage_energy(body, prob, cfg, priors, last)
    try:
        register(_Probe())
        priors = build_priors(body, cfg.priors)       # the registry changed: built again
        stage = last.with_weights(probe=2.0)
        with pytest.raises(ConfigError, match="probe term needs problem data floor"):
            stage_energy(body, prob, cfg, priors, stage)
        floor = torch.tensor([1.0, 2.0, 3.0, 4.0])
        withfloor = prob.with_data(floor=floor)
        _Probe.seen.clear()
        e = stage_energy(body, withfloor, cfg, priors, stage)
        assert torch.allclose(e - base, 2.0 * floor)
        assert _Probe.seen[0][0] is None                       # keypoints-only fast path
        rows = torch.tensor([3, 0, 0])
        assert torch.equal(withfloor.take(rows, {k: v[rows] for k, v in prob.init.items()}).data["floor"],
                           floor[rows])                        # gathered with every other row
        register(_Probe(frozenset({"floor", "vertices"})))
        priors = build_priors(body, cfg.priors)
        _Probe.seen.clear()
        stage_energy(body, withfloor, cfg, priors, stage)
        assert _Probe.seen[0][0].shape == (4, body.num_vertices, 3)
    finally:
        unregister("probe")


class _Model:
    """Stands in for a body model object."""


def test_fitting_caches_are_per_model_object():
    """A model made after another was collected never sees the other's entries, even at the
    same address (where an ``id()`` key would hand them over)."""
    a = _Model()
    per_model(a)["x"] = 1
    assert per_model(a)["x"] == 1
    address = id(a)
    del a
    b, alive = _Model(), []
    while id(b) != address and len(alive) < 10_000:   # CPython hands the freed block out again
        alive.append(b)
        b = _Model()
    if id(b) != address:
        pytest.skip("the allocator did not reuse the address: nothing to show")
    assert "x" not in per_model(b)
