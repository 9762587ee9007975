"""SMPLify-X mode (smplify.fitting.hands_face): who is fitted in it, and that the hands and face
stages after the body's search really fit the fingers and the face units."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from smplify.body import load_body_model
from smplify.camera import Camera, project_points
from smplify.fitting.config import FitConfig, apply_overrides
from smplify.fitting.fitter import fit_people
from smplify.fitting.hands_face import plan
from smplify.fitting.init import part_classes
from smplify.keypoints import Keypoints2D, convert_layout

# one hypothesis, no corpus starts: the body's search is short; the hands and face stages as shipped
FAST = ["hypotheses.yaws_deg=0.0", "hypotheses.keep_yaws=1", "hypotheses.pose_inits=1", "hypotheses.retrieved=0",
        "hypotheses.final_flips=0", "hypotheses.stage_keep=0,0,0,0"]
LAYOUT = "blazepose33_hands_face468"  # what BlazePoseDetector(hands=True, face=True) gives


@pytest.fixture(scope="module")
def bodies():
    return load_body_model("anny"), load_body_model("anny-hands-face")


def test_only_a_model_with_fingers_and_face_is_fitted_in_smplifyx_mode(bodies):
    anny, hf = bodies
    cfg = FitConfig()
    assert plan(anny, "wholebody133", cfg) is None  # the default model: body-only, as before
    p = plan(hf, "wholebody133", cfg)
    assert p.search_body is anny and p.body is hf and p.spec == "anny-hands-face"
    assert p.classes == (1, 2)
    assert plan(hf, "wholebody133", cfg.replace(face=False)).classes == (1,)
    assert plan(hf, "wholebody133", cfg.replace(hands_face_model="off")) is None
    on = plan(anny, "wholebody133", cfg.replace(hands_face_model="on"))
    assert on.search_body is anny and on.body.name == "anny-hands-face"


def test_part_classes_keep_the_feet_out_of_the_hands():
    names = ["left_foot_index", "left_index", "left_index2", "right_thumb4", "mp_face0", "face-3", "nose",
             "left_index_knuckle"]
    assert part_classes(names).tolist() == [0, 1, 1, 1, 2, 2, 0, 0]


def _scene(hf):
    """One person on ``hf``: fingers bent to half their flexion range, jaw open, eyes closed."""
    from smplify.priors.hand_prior import HandPrior

    prior = HandPrior(hf)
    pose = torch.zeros(1, hf.num_pose_joints, 3)
    pose[0, 15] = torch.tensor([0.0, 0.0, -0.6])  # an elbow bent, so the arm is not at rest
    local = torch.zeros(len(prior.rows), 3)
    local[:, 0] = 0.5 * prior.hi[:, 0]
    pose[0, prior.rows] = (prior.frames_t.transpose(-1, -2) @ local.unsqueeze(-1)).squeeze(-1)
    fu = torch.zeros(1, len(hf.face_unit_names))
    for u, v in (("jawOpen", 0.7), ("eyeBlinkLeft", 0.6), ("eyeBlinkRight", 0.6)):
        fu[0, hf.face_unit_names.index(u)] = v
    cam = Camera.from_fov(960, 1280, 50.0)
    go, tr = torch.tensor([[math.pi, 0.0, 0.0]]), torch.tensor([[0.0, 0.3, 1.8]])
    with torch.no_grad():
        out = hf(pose, hf.shape_default[None], go, tr, layout=LAYOUT, face_units=fu)
    xy = project_points(out.keypoints, cam.K_tensor()[None])[0].numpy().astype(np.float32)
    conf = np.broadcast_to(out.keypoint_valid.numpy().reshape(-1, xy.shape[0])[0], (xy.shape[0],))
    return prior, pose, fu, cam, Keypoints2D(LAYOUT, xy, conf.astype(np.float32).copy())


def _finger_deg(prior, pose, truth) -> float:
    import roma

    a = roma.rotvec_to_rotmat(torch.as_tensor(pose)[prior.rows])
    b = roma.rotvec_to_rotmat(truth[0, prior.rows])
    return float(torch.rad2deg(roma.rotmat_geodesic_distance(a, b)).median())


@pytest.fixture(scope="module")
def fitted(bodies):
    _, hf = bodies
    prior, pose, fu, cam, kp = _scene(hf)
    cfg = apply_overrides(FitConfig(), FAST)
    return prior, pose, fu, cam, kp, cfg, fit_people(hf, [kp], cam, cfg)


def test_fingers_and_face_units_are_fitted_after_the_body(fitted):
    prior, pose, fu, _, _, _, res = fitted
    p = res.people[0]
    assert p.ok and res.body_model == "anny-hands-face" and "hands_face" in res.timings and "whole_body" in res.timings
    assert p.pose.shape == (pose.shape[1], 3) and len(res.joint_names) == pose.shape[1] + 1
    flat = _finger_deg(prior, np.zeros_like(p.pose), pose)
    err = _finger_deg(prior, p.pose, pose)
    assert err < 0.75 * flat, (err, flat)  # the fingers bend as the points say (27 against 45 degrees)
    names = res.face_unit_names
    assert p.face_units.shape == (len(names),)
    assert p.face_units[names.index("jawOpen")] > 0.35
    assert p.face_units[names.index("eyeBlinkLeft")] > 0.3  # 0.6: 0.46 (0.12 without the face solve)
    # the units no point shows stay near neutral (the face prior)
    rest = [i for i, n in enumerate(names) if not n.startswith(("jaw", "eyeBlink", "mouth"))]
    assert np.median(np.abs(p.face_units[rest])) < 0.1
    d = res.to_dict()["people"][0]
    assert set(d["hand_pose"]) == {"left", "right"} and len(d["hand_pose"]["left"]["pose"]) == 16
    assert set(d["hands_face_keypoints2d"]) == {"left_hand", "right_hand", "face"}


def test_hand_and_face_points_fit_better_than_the_body_alone(bodies, fitted):
    """The 2D error of the hand and face points: the staged fit against the same fit without
    its hands and face stages and face solve (fingers at rest, face neutral)."""
    _, hf = bodies
    _, _, _, cam, kp, cfg, res = fitted
    bare = fit_people(hf, [kp], cam, cfg.replace(hands_face_stages=(), face_solve_iters=0))
    cls = part_classes(_joints(kp.layout))
    err = {}
    for r, name in ((res, "staged"), (bare, "bare")):
        e = np.linalg.norm(r.people[0].keypoints2d_fit - kp.xy, axis=-1)
        err[name] = {c: float(np.median(e[cls == c])) for c in (1, 2)}
    assert err["staged"][1] < 0.6 * err["bare"][1] and err["staged"][2] < 0.8 * err["bare"][2], err
    assert not np.any(bare.people[0].face_units)


def test_the_face_solve_brings_the_units_closer(bodies, fitted):
    """The Gauss-Newton face solve after the stages (FitConfig.face_solve_iters) against the
    same fit without it: the largest unit error (a blink here) falls from 0.48 to 0.14."""
    _, hf = bodies
    _, _, fu, cam, kp, cfg, res = fitted
    without = fit_people(hf, [kp], cam, cfg.replace(face_solve_iters=0)).people[0]
    err = lambda p: float(np.abs(p.face_units - fu[0].numpy()).max())  # noqa: E731
    assert err(res.people[0]) < 0.5 * err(without), (err(res.people[0]), err(without))
    assert "face_solve" in res.timings


def _joints(layout):
    from smplify.keypoints import get_layout

    return get_layout(layout).joints


def test_without_hand_or_face_points_the_stages_are_skipped(bodies):
    anny, hf = bodies
    _, _, _, cam, kp = _scene(hf)
    xy, conf = convert_layout(kp.xy, kp.conf, kp.layout, "coco17")
    body_kp = Keypoints2D("coco17", xy.astype(np.float32), conf.astype(np.float32))
    cfg = apply_overrides(FitConfig(), FAST)
    res = fit_people(hf, [body_kp], cam, cfg)
    p = res.people[0]
    assert res.body_model == "anny-hands-face" and "hands_face" not in res.timings
    assert not np.any(p.face_units) and not np.any(p.pose[30:])
    # the body is the anny fit's, carried over
    ref = fit_people(anny, [body_kp], cam, cfg).people[0]
    np.testing.assert_array_equal(p.pose[:30], ref.pose)
    np.testing.assert_array_equal(p.shape, ref.shape)


def test_without_hand_or_face_points_several_hypotheses_keep_their_energies(bodies):
    """A video's reference fit: body points only, two yaw hypotheses, one kept. The selection pairs
    each kept hypothesis with its own energy (it raised an IndexError when the body search's
    energies of every hypothesis went on with the kept ones)."""
    _, hf = bodies
    _, _, _, cam, kp = _scene(hf)
    xy, conf = convert_layout(kp.xy, kp.conf, kp.layout, "coco17")
    body_kp = Keypoints2D("coco17", xy.astype(np.float32), conf.astype(np.float32))
    cfg = apply_overrides(FitConfig(), [*FAST[2:], "hypotheses.yaws_deg=0.0,180.0", "hypotheses.keep_yaws=2"])
    p = fit_people(hf, [body_kp], cam, cfg).people[0]
    assert p.ok and not np.any(p.face_units)


def test_the_face_stage_frees_the_head_and_neck_alone(bodies):
    from smplify.fitting.blocks import HEAD_BONES, sub_blocks
    from smplify.fitting.config import HANDS_FACE_STAGES

    anny, hf = bodies
    assert sub_blocks(anny) == {}  # body-only fits: nothing new to free
    subs = dict(sub_blocks(hf)["pose"])
    names = list(hf.joint_names[1:])
    assert sorted(subs["head_pose"].tolist()) == sorted(names.index(n) for n in HEAD_BONES)
    assert "head_pose" in HANDS_FACE_STAGES[0].optimize and "pose" not in HANDS_FACE_STAGES[0].optimize
    assert HANDS_FACE_STAGES[0].weights["pose_prior"] == 0.0


def test_the_face_stage_moves_the_hands_head_and_face_only(bodies, fitted):
    """Stage ``hands_face`` frees two sub-blocks of ``pose``: the hand rows and the head rows
    change, every other body row stays where the body's search left it."""
    from smplify.fitting.blocks import hand_rows, head_rows
    from smplify.fitting.config import HANDS_FACE_STAGES

    _, hf = bodies
    _, _, _, cam, kp, cfg, _ = fitted
    bare = fit_people(hf, [kp], cam, cfg.replace(hands_face_stages=())).people[0]
    one = fit_people(hf, [kp], cam, cfg.replace(hands_face_stages=HANDS_FACE_STAGES[:1])).people[0]
    head, hands = head_rows(hf), hand_rows(hf, wrists=True)
    rest = [r for r in range(len(bare.pose)) if r not in head + hands]
    np.testing.assert_array_equal(one.pose[rest], bare.pose[rest])
    np.testing.assert_array_equal(one.global_orient, bare.global_orient)
    assert np.abs(one.pose[head] - bare.pose[head]).max() > 1e-4
    assert np.abs(one.pose[hands] - bare.pose[hands]).max() > 1e-3


def test_the_shape_is_solved_only_where_a_body_stage_follows(bodies, monkeypatch):
    """The face solve after the last stage holds the shape (freed there, the body's PA-MPJPE at
    2-3 m rose 0.9 mm: nothing refits the body to it); the earlier solves free it."""
    import smplify.fitting.hands_face as hfm

    _, hf = bodies
    _, _, _, cam, kp = _scene(hf)
    ridges, solve = [], hfm.solve_face
    monkeypatch.setattr(hfm, "solve_face", lambda *a, **k: ridges.append(k.get("shape_ridge")) or solve(*a, **k))
    cfg = apply_overrides(FitConfig(), FAST)
    fit_people(hf, [kp], cam, cfg)
    assert len(cfg.hands_face_stages) >= 2 and len(ridges) == len(cfg.hands_face_stages)
    assert ridges[-1] is None and all(r is not None for r in ridges[:-1])
    ridges.clear()
    fit_people(hf, [kp], cam, cfg.replace(face_solve_shape=False))
    assert ridges and all(r is None for r in ridges)


def test_the_hands_stage_starts_from_curled_fingers_where_a_hand_has_points(bodies, monkeypatch):
    """FitConfig.finger_start_deg: the hands stage starts each hand with points curled (flat,
    a finger bends towards the palm or away from it alike in 2D, and the fit took the backward
    bend); a hand without points keeps what the body's search gave it (nothing would move it)."""
    import smplify.fitting.hands_face as hfm

    _, hf = bodies
    prior, _, _, cam, kp = _scene(hf)
    names = _joints(kp.layout)
    conf = kp.conf.copy()
    conf[[i for i, n in enumerate(names) if n.startswith("left") and part_classes([n])[0] == 1]] = 0.0
    kp = Keypoints2D(kp.layout, kp.xy, conf)
    starts, fit_stages = [], hfm.search.fit_stages
    monkeypatch.setattr(hfm.search, "fit_stages",
                        lambda s, h, *a: (s.body is hf and starts.append(h.params["pose"].clone())) or fit_stages(s, h, *a))
    cfg = apply_overrides(FitConfig(), FAST).replace(finger_start_deg=20.0)
    res = fit_people(hf, [kp], cam, cfg)
    flex = torch.rad2deg(prior.local(starts[0]))[0, :, 0]
    right = [i for i, n in enumerate(prior.joint_names) if n in hf.hand_joint_names["right"] and "-2." in n]
    left = [i for i, n in enumerate(prior.joint_names) if n in hf.hand_joint_names["left"]]
    assert len(right) == 5 and flex[right].tolist() == pytest.approx([20.0] * len(right), abs=1e-3)
    new = [i for i in left if prior.rows[i] >= 30]  # the bones the body's search does not have
    assert flex[new].abs().max().item() < 1e-6
    assert np.abs(res.people[0].pose[prior.rows[new]]).max() < 0.02  # radians; curled: 0.35
