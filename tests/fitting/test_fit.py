"""End-to-end fits on anny with synthetic keypoints: accuracy, hypotheses, bad input, schema."""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.fitting.config import FitConfig, HypothesesConfig, PriorConfig
from smplify.fitting.fitter import choose_fit_layout, facing_direction, fit_people
from smplify.fitting.init import estimate_depth, yaw_rotvec
from smplify.fitting.result import FitResult
from smplify.keypoints import Keypoints2D


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


FAST = FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False), hypotheses=HypothesesConfig((0.0, 180.0)))


def _scene(body, yaw=0.3, z=4.0, layout="coco17_feet", seed=0):
    g = torch.Generator().manual_seed(seed)
    pose = torch.randn(1, 30, 3, generator=g) * 0.1
    shape = body.shape_default[None].clone()
    go = yaw_rotvec(torch.tensor([yaw]))
    tr = torch.tensor([[0.2, 0.1, z]])
    cam = Camera.from_fov(800, 1000, 55.0)
    with torch.no_grad():
        out = body(pose, shape, go, tr, layout=layout)
    xy = project_points(out.keypoints, cam.K_tensor())[0].numpy()
    return cam, xy, out.keypoints[0].numpy(), go


def test_choose_fit_layout(body):
    assert choose_fit_layout(body, "coco17") == "coco17"
    assert choose_fit_layout(body, "blazepose") == "blazepose33"


def test_depth_from_similar_triangles(body):
    cam, xy, _, _ = _scene(body, yaw=0.0, z=5.0)
    from smplify.fitting.problem import rest_keypoints
    _, rest3d = rest_keypoints(body, "coco17_feet")
    from smplify.keypoints import get_layout
    z = estimate_depth(xy, np.ones(len(xy)), rest3d, get_layout("coco17_feet").joints, cam.fx)
    assert 4.0 < z < 6.0


def test_fit_recovers_synthetic_body(body):
    cam, xy, xyz, go = _scene(body, yaw=0.4, z=4.0)
    res = fit_people(body, [Keypoints2D("coco17_feet", xy, np.ones(len(xy)))], cam, FAST)
    p = res.people[0]
    assert p.ok
    assert p.quality.reproj_median_px < 2.0
    assert all(np.isfinite(v).all() for v in p.params().values())
    # facing the right way, at about the right depth
    f = facing_direction(torch.as_tensor(p.global_orient)[None])[0]
    assert float(f @ facing_direction(go)[0]) > 0.5
    assert abs(p.transl[2] - 4.0) < 0.6
    assert set(res.timings) >= {"camera", "stage1", "stage4", "total"}
    # result.json round trip
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    back = FitResult.from_dict(d)
    assert np.allclose(back.people[0].pose, p.pose, atol=1e-5)
    assert d["people"][0]["keypoints3d_coco17"]["xyz"] and len(d["people"][0]["keypoints3d_coco17"]["xyz"]) == 17


def test_a_clean_fit_has_no_warnings(body):
    """The whole body in view, fitted well: no warning at all (neither quality flags nor an
    ambiguous facing direction)."""
    cam, xy, _, _ = _scene(body, yaw=0.4, z=4.0)
    p = fit_people(body, [Keypoints2D("coco17_feet", xy, np.ones(len(xy)))], cam, FitConfig()).people[0]
    assert p.ok and p.quality.warnings == ()


def test_synthetic_fits_meet_a_pa_mpjpe_bound(body):
    """Six scenes of the synthetic benchmark (``bench_fit_synthetic.py``: held-out corpus poses,
    random shapes, cameras and yaws, 2 px noise) with the default settings: PA-MPJPE mean 44 mm,
    median 38 (one hypothesis instead of the search: 117 / 110; no pose prior: 60 / 62)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_fit_synthetic as syn

    sc = syn.make_scenes(body, 6, 7)
    pa = []
    for i in range(6):
        xy = sc["xy"][i] + np.random.default_rng(i).normal(0, 2, sc["xy"][i].shape)
        kp = Keypoints2D("coco17_feet", xy.astype(np.float32), np.ones(len(xy), np.float32))
        p = fit_people(body, [kp], sc["cams"][i], FitConfig()).people[0]
        gt = sc["xyz"][i]
        pa.append(np.linalg.norm(syn.procrustes(p.keypoints3d, gt) - gt, axis=-1).mean() * 1000)
    assert np.mean(pa) < 55.0 and np.median(pa) < 45.0, pa


def test_back_facing_person_is_found_by_hypotheses(body):
    cam, xy, xyz, go = _scene(body, yaw=math.pi - 0.3, z=3.5, seed=1)
    res = fit_people(body, [Keypoints2D("coco17_feet", xy, np.ones(len(xy)))], cam, FAST)
    f = facing_direction(torch.as_tensor(res.people[0].global_orient)[None])[0]
    assert float(f @ facing_direction(go)[0]) > 0.5


@pytest.mark.parametrize("roll", [2.5, -2.5])
def test_inverted_person_fits_from_the_rolled_start(body, roll):
    """A body upside down in the image (a handstand, a cartwheel) fits the right way up: the
    hypotheses start rolled along the 2D torso (``torso_roll``). Started upright, the same fits
    ended with the body's up axis 40-60 degrees off (cosine 0.46-0.76)."""
    from smplify.fitting.init import oriented_rotvec

    g = torch.Generator().manual_seed(2)
    pose = torch.randn(1, 30, 3, generator=g) * 0.1
    go = oriented_rotvec(torch.tensor([0.3]), torch.tensor([roll]))
    cam = Camera.from_fov(1000, 800, 55.0)
    with torch.no_grad():
        out = body(pose, body.shape_default[None], go, torch.tensor([[0.0, 0.2, 4.0]]), layout="coco17_feet")
    xy = project_points(out.keypoints, cam.K_tensor())[0].numpy()
    res = fit_people(body, [Keypoints2D("coco17_feet", xy, np.ones(len(xy)))], cam, FAST)
    p = res.people[0]
    assert p.ok and p.quality.reproj_median_px < 3.0
    up = torch.as_tensor(_rotmat(p.global_orient))[:, 1]         # the model's up axis, camera frame
    want = _rotmat(go[0].numpy())[:, 1]
    assert float(up @ torch.as_tensor(want)) > 0.9


def _rotmat(rv):
    import roma

    return roma.rotvec_to_rotmat(torch.as_tensor(np.asarray(rv), dtype=torch.float32)).numpy()


def test_bad_input_gives_not_enough_keypoints(body):
    cam = Camera.from_fov(640, 480)
    zero = Keypoints2D("coco17", np.full((17, 2), 100.0), np.zeros(17))
    nan = Keypoints2D("coco17", np.full((17, 2), np.nan), np.ones(17))
    three = np.zeros(17)
    three[[5, 6, 11]] = 1
    few = Keypoints2D("coco17", np.random.default_rng(0).uniform(0, 400, (17, 2)), three)
    res = fit_people(body, [zero, nan, few], cam, FAST)
    for p in res.people:
        assert not p.ok
        assert any("not enough keypoints" in w for w in p.quality.warnings)
        assert p.pose is None
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["people"][0]["pose"] is None


def test_partly_outside_image_still_fits(body):
    cam, xy, _, _ = _scene(body, yaw=0.0, z=2.0)
    xy = xy.copy()
    xy[:, 1] += 350.0  # feet below the image border
    conf = np.ones(len(xy))
    # Noise-free keypoints of a close-up body: let the stages run to convergence, so the check is
    # about the cut-off feet, not about where the default iteration caps stop (which varies by a
    # px or two with the CPU thread count's round-off).
    cfg = FAST.replace(stages=tuple(dataclasses.replace(s, max_iters=80) for s in FAST.stages))
    res = fit_people(body, [Keypoints2D("coco17_feet", xy, conf)], cam, cfg)
    p = res.people[0]
    assert p.ok and p.quality.reproj_median_px < 3.0
    assert "partly outside the image" in p.quality.warnings


def test_upper_body_only_warns(body):
    cam, xy, _, _ = _scene(body, yaw=0.0, z=3.0)
    conf = np.ones(len(xy))
    conf[13:] = 0
    res = fit_people(body, [Keypoints2D("coco17_feet", xy, conf)], cam, FAST)
    p = res.people[0]
    assert p.ok
    assert "only upper body visible" in p.quality.warnings
    assert all(np.isfinite(v).all() for v in p.params().values())


def test_fixed_shape_holds_named_parameters(body):
    """``fixed_shape`` keeps those shape parameters at their start; the others are still fitted;
    an unknown name is refused naming the model's parameters."""
    from smplify.body.anny_model import LOCAL_NAMES
    from smplify.errors import ConfigError

    cam, xy, _, _ = _scene(body, yaw=0.4, z=4.0)
    kp = [Keypoints2D("coco17_feet", xy * 1.0, np.ones(len(xy)))]
    cfg = FAST.replace(fixed_shape=LOCAL_NAMES + ("height",))
    p = fit_people(body, kp, cam, cfg).people[0]
    assert p.ok and p.quality.reproj_median_px < 3.0
    d0 = body.shape_default.numpy()
    fixed = [body.shape_names.index(n) for n in cfg.fixed_shape]
    free = [i for i in range(body.num_shape) if i not in fixed]
    assert np.array_equal(p.shape[fixed], d0[fixed])
    assert np.abs(p.shape[free] - d0[free]).max() > 1e-4
    with pytest.raises(ConfigError, match="beta0.*not among"):
        fit_people(body, kp, cam, FAST.replace(fixed_shape=("beta0",)))
    with pytest.raises(ConfigError, match="tuple of shape parameter names"):
        FAST.replace(fixed_shape="height")


def test_anny_images_fit_the_local_changes_unless_held(body):
    """A single image fits anny's 9 local changes by default (``default_fixed_shape == ()``);
    ``fixed_shape=LOCAL_NAMES`` holds them at 0, as video windows do (``sequence_fixed_shape``)."""
    from smplify.body.anny_model import LOCAL_NAMES

    assert body.default_fixed_shape == () and body.sequence_fixed_shape == LOCAL_NAMES
    cam, xy, _, _ = _scene(body, yaw=0.4, z=4.0)
    kp = [Keypoints2D("coco17_feet", xy, np.ones(len(xy)))]
    p = fit_people(body, kp, cam, FAST).people[0]
    assert p.ok and np.abs(p.shape[6:]).max() > 1e-4
    q = fit_people(body, kp, cam, FAST.replace(fixed_shape=LOCAL_NAMES)).people[0]
    assert q.ok and np.array_equal(q.shape[6:], np.zeros(9, np.float32))


def test_smpl_family_fit_frees_every_shape_parameter(tmp_path):
    """An SMPL-family model declares no default-fixed shape: the fit moves its betas, and
    ``fixed_shape`` holds the ones named."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "priors"))
    from chain_body import smpl_family_body

    smpl = smpl_family_body("smpl", tmp_path)
    assert smpl.default_fixed_shape == ()
    layout = smpl.layouts[0]
    g = torch.Generator().manual_seed(0)
    p = smpl.zero_params(1)
    p["shape"] = torch.randn(1, smpl.num_shape, generator=g)
    p["transl"] = torch.tensor([[0.0, 0.2, 4.0]])
    cam = Camera.from_fov(800, 1000, 55.0)
    with torch.no_grad():
        out = smpl(**p, layout=layout)
    valid = out.keypoint_valid.numpy()
    xy = project_points(out.keypoints, cam.K_tensor())[0].numpy()
    kp = [Keypoints2D(layout, xy, valid.astype(np.float32))]
    fit = fit_people(smpl, kp, cam, FAST).people[0]
    assert fit.ok and np.abs(fit.shape).max() > 1e-3
    held = fit_people(smpl, kp, cam, FAST.replace(fixed_shape=("beta0", "beta1"))).people[0]
    assert held.ok and np.array_equal(held.shape[:2], np.zeros(2, np.float32))


@pytest.mark.parametrize("kind", ["anny", "smpl"])
def test_rigid_camera_stage_matches_the_body_model(body, kind, tmp_path, monkeypatch):
    """The camera stage's rigid shortcut (posed once, then rotated about the root and moved)
    gives the energies and gradients of running the body model every evaluation."""
    import smplify.fitting.core as core
    from smplify.fitting.fitter import prepare_problem
    from smplify.fitting.optimizer import energy_and_grad
    from smplify.fitting.terms import build_priors

    model = body
    if kind == "smpl":
        import sys
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "priors"))
        from chain_body import smpl_family_body

        model = smpl_family_body("smpl", tmp_path)
    layout = "coco17" if "coco17" in model.layouts else model.layouts[0]
    g = torch.Generator().manual_seed(2)
    cam = Camera.from_fov(800, 1000, 55.0)
    p = model.zero_params(1)
    p["transl"] = torch.tensor([[0.1, 0.2, 4.0]])
    with torch.no_grad():
        out = model(**p, layout=layout)
    xy = project_points(out.keypoints, cam.K_tensor())[0].numpy() + 3.0
    kp = Keypoints2D(layout, xy, out.keypoint_valid.numpy().astype(np.float32))
    cfg = FAST
    prob = prepare_problem(model, [kp, kp], [cam, cam], cfg, layout, (0.0, 180.0))
    init = dict(prob.init)
    init["pose"] = init["pose"] + 0.2 * torch.randn(init["pose"].shape, generator=g)
    init["global_orient"] = init["global_orient"] + 0.3 * torch.randn(prob.batch, 3, generator=g)
    prob = prob.with_init(init)
    priors = build_priors(model, cfg.priors)
    cam_stage = cfg.camera.as_stage()
    free = ("global_orient", "transl")
    res, noise = {}, None
    for rigid in (True, False):
        monkeypatch.setattr(core, "RIGID_CAMERA_STAGE", rigid)
        P = core._Params(model, prob, priors, False)
        fn = energy_and_grad(core._stage_energy(model, P, cam_stage, cfg, free))
        x = P.pack(free)
        noise = 0.05 * torch.randn(x.shape, generator=g) if noise is None else noise
        x = x + noise
        res[rigid] = fn(x, torch.arange(P.U)), fn(x[1:], torch.arange(1, P.U))
    for (f1, g1), (f2, g2) in zip(res[True], res[False]):
        g1, g2 = g1(), g2()  # energy_and_grad's gradients come lazily
        assert torch.allclose(f1, f2, rtol=1e-4, atol=1e-4) and torch.allclose(g1, g2, rtol=1e-3, atol=1e-3)


def test_points_in_one_pixel_or_far_outside_the_image_are_not_fitted(body):
    """Identical points carry no pose, and a body 1e7 px away is not in the picture: both come out
    ``ok=False`` with the reason, while a person reaching past the image's edge is still fitted."""
    cam = Camera.from_fov(640, 480)
    rng = np.random.default_rng(1)
    person = rng.uniform(200, 400, (17, 2))
    same = Keypoints2D("coco17", np.tile([[320.0, 240.0]], (17, 1)), np.ones(17))
    far = Keypoints2D("coco17", person * 1e7 / 640, np.ones(17))
    off_edge = Keypoints2D("coco17", person + [300.0, 0.0], np.ones(17))   # half of it past x = 640
    res = fit_people(body, [same, far, off_edge], cam, FAST)
    assert not res.people[0].ok and any("identical points" in w for w in res.people[0].quality.warnings)
    assert not res.people[1].ok and any("outside the image" in w for w in res.people[1].quality.warnings)
    assert res.people[2].ok
