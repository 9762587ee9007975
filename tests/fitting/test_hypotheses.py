"""Starting-point machinery: yaw rotations, limb depth flips, corpus retrieval."""

import math

import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.fitting.search import facing_direction
from smplify.fitting.flips import flip_variants, limb_flip_pairs, world_rotations
from smplify.fitting.init import yaw_rotvec


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def test_yaw_zero_faces_the_camera():
    f = facing_direction(yaw_rotvec(torch.tensor([0.0, math.pi])))
    assert torch.allclose(f[0], torch.tensor([0.0, 0.0, -1.0]), atol=1e-5)  # towards the camera (-z)
    assert torch.allclose(f[1], torch.tensor([0.0, 0.0, 1.0]), atol=1e-5)


def test_world_rotations_match_forward_kinematics(body):
    g = torch.Generator().manual_seed(0)
    pose = torch.randn(2, 30, 3, generator=g) * 0.3
    go = torch.randn(2, 3, generator=g)
    p = body.zero_params(2)
    with torch.no_grad():
        posed = body(pose, p["shape"], go, p["transl"]).joints
        rest = body(**p).joints
    G = world_rotations(body, pose, go)
    j, c = limb_flip_pairs(body)[0]
    d_rest = rest[:, c] - rest[:, j]
    assert torch.allclose((G[:, j] @ d_rest[..., None])[..., 0], posed[:, c] - posed[:, j], atol=1e-5)


def test_flip_keeps_the_projection_and_moves_the_limb(body):
    p = body.zero_params(1)
    p["pose"] = torch.zeros(1, 30, 3)
    p["global_orient"] = yaw_rotvec(torch.tensor([0.4]))
    p["transl"] = torch.tensor([[0.0, 0.0, 6.0]])
    pairs = limb_flip_pairs(body)
    assert len(pairs) == 8
    v = flip_variants(body, p, pairs)
    assert v["pose"].shape == (9, 30, 3) and torch.equal(v["pose"][0], p["pose"][0])
    K = Camera.from_fov(1000, 1000, 50).K_tensor()
    with torch.no_grad():
        j = body(**v).joints
    uv = project_points(j, K)
    # the flipped bone's child: few pixels of 2D change, centimetres of 3D change (for bones not
    # already perpendicular to the ray)
    moved = [float((j[k + 1, c] - j[0, c]).norm()) for k, (_, c) in enumerate(pairs)]
    shift2d = [float((uv[k + 1, c] - uv[0, c]).norm()) for k, (_, c) in enumerate(pairs)]
    assert max(moved) > 0.1
    assert max(s / max(m, 1e-3) for s, m in zip(shift2d, moved) if m > 0.05) < 60.0  # px per metre moved


def test_retrieval_finds_the_yaw_of_a_corpus_pose(body):
    from smplify.fitting.retrieval import corpus_bank, retrieve_starts

    bank = corpus_bank(body, "coco17_feet", max_poses=500)
    if bank is None:
        pytest.skip("no pose corpus")
    poses, _ = bank
    yaw = 2 * math.pi * 3 / 12
    p = body.zero_params(1)
    p["pose"] = poses[7:8]
    p["global_orient"] = yaw_rotvec(torch.tensor([yaw]))
    p["transl"] = torch.tensor([[0.0, 0.0, 5.0]])
    cam = Camera.from_fov(800, 800, 50)
    with torch.no_grad():
        kp = body(**p, layout="coco17_feet").keypoints
    xy = project_points(kp, cam.K_tensor())[0]
    starts = retrieve_starts(bank, xy, torch.ones(23), 2)
    assert starts and abs(starts[0][1] - yaw) < 1e-6
    assert torch.allclose(starts[0][0], poses[7])


def test_retrieval_moments_match_rotating_every_pose(body):
    """The moment form of the 2D alignment scores equals rotating each bank pose by each yaw and
    aligning it (similarity, least squares) to the keypoints directly."""
    from smplify.fitting import retrieval

    bank = retrieval.corpus_bank(body, "coco17_feet", max_poses=300)
    if bank is None:
        pytest.skip("no pose corpus")
    poses, kp = bank
    g = torch.Generator().manual_seed(5)
    xy = torch.rand(23, 2, generator=g) * torch.tensor([200.0, 500.0]) + 300.0
    xy[:, 1] = xy[:, 1].sort().values  # top (head) to bottom (feet), as an upright person
    conf = (torch.rand(23, generator=g) > 0.2).float()
    w = conf / conf.sum()
    t = torch.complex(*(xy - (w[:, None] * xy).sum(0)).T)
    scores = []
    for k in range(12):
        R = retrieval._rotmat(yaw_rotvec(torch.tensor(2 * math.pi * k / 12)))
        P = (kp @ R.T)[..., :2]
        pc = torch.complex(*(P - (w[None, :, None] * P).sum(1, keepdim=True)).permute(2, 0, 1))
        cross = (w * pc.conj() * t).sum(-1)
        res = 1 - cross.abs() ** 2 / ((w * pc.abs() ** 2).sum(-1) * (w * t.abs() ** 2).sum())
        res = torch.where(torch.angle(cross).abs() < math.radians(60), res, torch.full_like(res, math.inf))
        scores.append((float(res.min()), k, int(res.argmin())))
    scores.sort()
    starts = retrieval.retrieve_starts(bank, xy, conf, 1)
    assert starts and math.isclose(starts[0][1], 2 * math.pi * scores[0][1] / 12)
    assert torch.equal(starts[0][0], poses[scores[0][2]])


def test_flip_combinations_keep_the_projection_of_every_limb_point(body):
    from smplify.fitting.flips import flip_combinations, limb_chains

    g = torch.Generator().manual_seed(3)
    p = body.zero_params(2)
    p["pose"] = torch.randn(2, 30, 3, generator=g) * 0.3
    p["global_orient"] = yaw_rotvec(torch.tensor([0.4, 2.0]))
    p["transl"] = torch.tensor([[0.0, 0.0, 20.0], [0.3, 0.0, 20.0]])  # far: nearly weak perspective
    chains = limb_chains(body)
    assert len(chains) == 4
    v = flip_combinations(body, p, chains)
    assert v["pose"].shape == (2 * 256, 30, 3)
    assert torch.allclose(v["pose"][0], p["pose"][0], atol=1e-5)
    assert torch.allclose(v["pose"][256], p["pose"][1], atol=1e-5)
    K = Camera.from_fov(1000, 1000, 50).K_tensor()
    with torch.no_grad():
        j = body(**v).joints
    uv = project_points(j, K).view(2, 256, -1, 2)
    j = j.view(2, 256, -1, 3)
    idx = [c for t in chains for c in t]
    assert float((uv[:, :, idx] - uv[:, :1, idx]).norm(dim=-1).max()) < 2.0  # px
    # every limb's variants differ in depth (3 of the 4 move the elbow/knee or the wrist/ankle)
    moved = (j[:, :, idx] - j[:, :1, idx]).norm(dim=-1).amax(-1)  # (2, 256)
    assert int((moved > 0.02).sum()) > 2 * 200
    # bone lengths are kept: the flips only rotate bones
    for u, lo, e in chains:
        for a, b in ((u, lo), (lo, e)):
            L = (j[:, :, a] - j[:, :, b]).norm(dim=-1)
            assert torch.allclose(L, L[:, :1].expand_as(L), atol=1e-4)


def _coco_person(body, offset_px: float = 0.0):
    """A camera and the COCO-17 keypoints of the rest body 4 m away, turned 0.3 rad, shifted by
    ``offset_px`` pixels."""
    from smplify.keypoints import Keypoints2D

    cam = Camera.from_fov(800, 600, 55)
    p = body.zero_params(1)
    p["global_orient"] = yaw_rotvec(torch.tensor([0.3]))
    p["transl"] = torch.tensor([[0.0, 0.2, 4.0]])
    with torch.no_grad():
        xy = project_points(body(**p, layout="coco17").keypoints, cam.K_tensor())[0].numpy()
    return cam, Keypoints2D("coco17", xy + offset_px, torch.ones(17).numpy())


def test_stage_energy_matches_the_optimiser_start(body):
    """stage_energy scores parameters without moving them: a zero-iteration fit's energy."""
    from smplify.fitting.config import FitConfig
    from smplify.fitting.core import stage_energy
    from smplify.fitting.fitter import prepare_problem
    from smplify.fitting.terms import build_priors

    cfg = FitConfig().without_camera()
    cam, kp = _coco_person(body, offset_px=3.0)
    prob = prepare_problem(body, [kp, kp], [cam, cam], cfg, "coco17", (0.0,))
    priors = build_priors(body, cfg.priors)
    e = stage_energy(body, prob, cfg, priors, cfg.stages[-1], chunk=1)
    assert e.shape == (2,) and torch.isfinite(e).all() and float(e[0]) > 0
    assert torch.allclose(e[0], e[1])
    stage0 = cfg.stages[-1].with_weights(pose_prior=0.0, bending=0.0, capsules=0.0, shape_prior=0.0)
    e0 = stage_energy(body, prob, cfg, priors, stage0)
    assert float(e0[0]) < float(e[0])  # the priors add to it
    # the gravity prior adds its weight times its energy of the posed joints
    w_g = cfg.stages[-1].weights["gravity"]
    assert priors.status["gravity"] == "GravityPrior" and w_g > 0
    no_g = cfg.stages[-1].with_weights(gravity=0.0)
    e_ng, joints = stage_energy(body, prob, cfg, priors, no_g, return_joints=True)
    g = priors.terms["gravity"].prior(joints)
    assert float(g[0]) >= 0.0
    assert torch.allclose(e - e_ng, w_g * g, atol=1e-4)
    # the rest pose standing upright in the camera frame costs little (its legs splay 7-8 degrees)
    rest = body.zero_params(1)
    rest["global_orient"] = yaw_rotvec(torch.tensor([0.3]))
    assert float(priors.terms["gravity"].prior(body(**rest).joints)) < 1.0 < float(g[0])


def test_stage_depth_weight_pulls_the_depth_towards_its_estimate(body):
    """The ``depth`` term adds ``depth * ((z - z0) / z0)**2``; 0 leaves the energy alone."""
    from smplify.fitting.config import FitConfig
    from smplify.fitting.core import stage_energy
    from smplify.fitting.fitter import prepare_problem
    from smplify.fitting.terms import build_priors

    cfg = FitConfig().without_camera()
    cam, kp = _coco_person(body, offset_px=3.0)
    prob = prepare_problem(body, [kp], [cam], cfg, "coco17", (0.0,))
    priors = build_priors(body, cfg.priors)
    last = cfg.stages[-1]
    assert last.weights.get("depth", 0.0) == 0.0
    e0 = stage_energy(body, prob, cfg, priors, last)
    e1 = stage_energy(body, prob, cfg, priors, last.with_weights(depth=50.0))
    z0 = prob.data["depth0"]
    dz = (prob.init["transl"][:, 2] - z0) / z0
    assert float(dz.abs()) > 1e-3  # the start is not exactly at the estimate
    assert torch.allclose(e1 - e0, 50.0 * dz * dz, rtol=1e-4, atol=1e-5)


def test_distinct_lowest_skips_near_duplicates():
    from smplify.fitting.search import _distinct_lowest

    joints = torch.zeros(5, 2, 3)
    joints[1, 0, 0] = 0.01   # a near-duplicate of 0
    joints[2, 0, 0] = 0.5
    joints[3, 0, 0] = 0.51   # a near-duplicate of 2
    joints[4, 1, 2] = 0.3
    energy = torch.tensor([1.0, 1.1, 1.2, 1.3, 5.0])
    assert _distinct_lowest(energy, joints, 3).tolist() == [0, 2, 4]
    assert _distinct_lowest(energy, joints, 5).tolist() == [0, 2, 4, 1, 3]  # padded by energy
    energy[0] = float("inf")
    assert _distinct_lowest(energy, joints, 2).tolist() == [1, 2]


def test_fit_with_depth_search_keeps_that_many_hypotheses(body):
    import dataclasses

    from smplify.fitting.config import FitConfig
    from smplify.fitting.fitter import fit_selected

    cfg = FitConfig()
    cfg = cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, depth_search=3, depth_search_hyps=2,
                                                     stage_keep=(), final_flips=0))
    cam, kp = _coco_person(body)
    sel = fit_selected(body, [kp, kp], [cam, cam], cfg, "coco17")
    assert sel.hyp_energy.shape == (2, 3) and "depth_search" in sel.timings
    assert sel.hyp_facing.shape[1] == len(cfg.hypotheses.yaws_deg) + cfg.hypotheses.retrieved
    assert torch.isfinite(sel.hyp_energy).all()


def test_depth_search_picks_the_lowest_distinct_limb_flips(body):
    """The depth search's candidates: limb flip combinations of the best hypotheses, each more
    than 5 cm from the others at some joint, in order of their energy at the next stage's
    weights, the lowest no higher than the best hypothesis itself (flipping nothing is one of
    the combinations)."""
    import dataclasses

    from smplify.fitting import search
    from smplify.fitting.config import FitConfig
    from smplify.fitting.core import stage_energy

    cfg = FitConfig()
    cfg = cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, depth_search=4, depth_search_hyps=2,
                                                     stage_keep=(), final_flips=0))
    cam, kp = _coco_person(body, offset_px=2.0)
    s = search.Search(body, cfg, None, [kp], [cam], "coco17")
    h = search.starts(s)
    for step in (search.retrieval, search.camera, search.early_stages):
        h = step(s, h)
    d = search.depth_search(s, h)
    assert d.per_person == 4 and d.energy is None and torch.equal(d.before_flips[0], h.energy)
    nxt = cfg.stages[cfg.hypotheses.flip_after]
    best2 = torch.topk(-h.energy[0], 2).indices                   # the hypotheses flipped
    e_src = stage_energy(body, h.problem, s.no_cam, s.priors, nxt)[best2]
    e, joints = stage_energy(body, d.problem, s.no_cam, s.priors, nxt, return_joints=True)
    assert bool((e[1:] >= e[:-1] - 1e-4).all())                    # lowest first
    assert float(e[0]) <= float(e_src.min()) + 1e-3                 # the best is never lost
    gaps = (joints[:, None] - joints[None]).norm(dim=-1).amax(-1)   # (4, 4) largest joint distance
    assert float(gaps[~torch.eye(4, dtype=torch.bool)].min()) > 0.05
    # the flips move limbs in depth, not on screen: every candidate fits the 2D about as well
    # as the hypotheses it came from
    assert float(e.max()) < 3.0 * float(e_src.min()) + 50.0


def test_final_flips_refit_the_winner_and_its_flips_and_keep_the_lowest(body):
    import dataclasses

    from smplify.fitting.config import FitConfig
    from smplify.fitting.fitter import fit_selected

    cfg = FitConfig()
    hc = cfg.hypotheses
    assert hc.final_flips > 0 and hc.depth_search == 0  # the default search
    cam, kp = _coco_person(body)
    sel = fit_selected(body, [kp, kp], [cam, cam], cfg, "coco17")
    # each person: the winner continuing, then its final_flips distinct flip combinations
    assert sel.hyp_energy.shape == (2, 1 + hc.final_flips) and "final_flips" in sel.timings
    assert torch.isfinite(sel.hyp_energy).all()
    assert torch.equal(sel.hyp_energy.argmin(1), sel.best)
    flips = sel.hyp_params["pose"].view(2, 1 + hc.final_flips, -1)
    assert (flips[:, 1:] - flips[:, :1]).abs().amax(-1).min() > 1e-3  # the flips are other poses
    off = cfg.replace(hypotheses=dataclasses.replace(hc, final_flips=0))
    sel0 = fit_selected(body, [kp, kp], [cam, cam], off, "coco17")   # the same batch: the same fits up to there
    assert "final_flips" not in sel0.timings and sel0.hyp_energy.shape == (2, hc.stage_keep[-1])
    # the winner goes on for final_flip_iters more iterations, so the end is no higher
    assert bool((sel.hyp_energy.amin(1) <= sel0.hyp_energy.amin(1) + 1e-4).all())


def test_torso_roll_and_oriented_rotvec_agree_on_screen(body):
    """A body started with the 2D torso roll has its projected torso along the 2D torso."""
    import numpy as np

    from smplify.fitting.init import oriented_rotvec, torso_roll

    names = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
    conf = np.ones(4, np.float32)
    up = np.array([[10.0, 0.0], [-10.0, 0.0], [10.0, 50.0], [-10.0, 50.0]])  # shoulders above the hips
    assert abs(torso_roll(up, conf, names)) < 1e-9
    right = np.array([[50.0, 10.0], [50.0, -10.0], [0.0, 10.0], [0.0, -10.0]])  # lying, head to the right
    assert math.isclose(torso_roll(right, conf, names), math.pi / 2, abs_tol=1e-9)
    assert torso_roll(up, np.array([1, 1, 0, 0], np.float32), names) == 0.0  # no hips: no roll
    cam = Camera.from_fov(1000, 1000, 50)
    p = body.zero_params(2)
    p["global_orient"] = oriented_rotvec(torch.tensor([0.0, 0.7]), torch.tensor([math.pi / 2, -0.6]))
    p["transl"] = torch.tensor([[0.0, 0.0, 5.0], [0.0, 0.0, 5.0]])
    with torch.no_grad():
        kp = body(**p, layout="coco17").keypoints
    uv = project_points(kp, cam.K_tensor()).numpy()
    from smplify.keypoints import get_layout

    idx = [get_layout("coco17").joints.index(n) for n in names]
    for b, want in ((0, math.pi / 2), (1, -0.6)):
        got = torso_roll(uv[b, idx], conf, names)
        assert abs(got - want) < math.radians(6), (b, got, want)
    # zero roll is the plain yaw hypothesis
    assert torch.allclose(oriented_rotvec(torch.tensor([0.3]), torch.tensor([0.0])), yaw_rotvec(torch.tensor([0.3])), atol=1e-6)


def test_fit_with_limb_flips_refits_one_copy_per_bone(body):
    import dataclasses

    from smplify.fitting.config import FitConfig
    from smplify.fitting.fitter import fit_selected

    cfg = FitConfig()
    cfg = cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, depth_search=0, limb_flips=True,
                                                     stage_keep=(), final_flips=0))
    cam, kp = _coco_person(body)
    sel = fit_selected(body, [kp], [cam], cfg, "coco17")
    assert sel.hyp_energy.shape == (1, 1 + len(limb_flip_pairs(body))) and "flips" in sel.timings
    assert "depth_search" not in sel.timings and torch.isfinite(sel.hyp_energy).all()


def test_lowest_per_person_keeps_order_and_skips_nan():
    from smplify.fitting.search import lowest_per_person

    E = torch.tensor([[3.0, 1.0, 2.0, 0.5], [float("nan"), 4.0, 9.0, 5.0]])
    assert lowest_per_person(E, 2).tolist() == [1, 3, 5, 7]
    assert lowest_per_person(E, 1).tolist() == [3, 5]


def test_stage_keep_prunes_hypotheses_between_stages(body):
    """``stage_keep`` lets only each person's best hypotheses into a stage: the final energies have
    that many columns, the stage before the depth search too, and the fit is still good."""
    import dataclasses

    import numpy as np

    from smplify.fitting.config import FitConfig
    from smplify.fitting.fitter import fit_selected

    cfg = FitConfig()
    cfg = cfg.replace(hypotheses=dataclasses.replace(cfg.hypotheses, stage_keep=(0, 3, 0, 1), depth_search=8,
                                                     final_flips=0))
    cam, kp = _coco_person(body)
    sel = fit_selected(body, [kp, kp], [cam, cam], cfg, "coco17")
    assert sel.hyp_energy.shape == (2, 1) and sel.yaw_energy.shape == (2, 3)
    assert "prune_stage2" in sel.timings and "prune_stage4" in sel.timings
    with torch.no_grad():
        out = body(**sel.params, layout="coco17")
    uv = project_points(out.keypoints, cam.K_tensor()).numpy()
    ok = kp.conf > 0
    assert np.median(np.linalg.norm(uv[0][ok] - kp.xy[ok], axis=-1)) < 5.0


def test_stage_keep_passes_the_lowest_at_the_next_stage_weights(body):
    """The hypotheses that enter a pruned stage are each person's ``keep`` lowest at that stage's
    weights after the stage before, and they go on exactly as if fitted alone from there."""
    from smplify.fitting import search
    from smplify.fitting.config import FitConfig
    from smplify.fitting.core import stage_energy

    cfg = FitConfig()
    cam, kp = _coco_person(body, offset_px=2.0)
    cam2, kp2 = _coco_person(body, offset_px=-3.0)
    s = search.Search(body, cfg, None, [kp, kp2], [cam, cam2], "coco17")
    h = search.camera(s, search.retrieval(s, search.starts(s)))
    H = h.per_person
    s1, s2 = cfg.stages[:2]
    one = search.fit_stages(s, h, (s1,))
    E = stage_energy(body, one.problem, s.no_cam, s.priors, s2).view(2, H)
    want = torch.cat([i * H + torch.argsort(E[i])[:3].sort().values for i in range(2)])
    pruned = search.fit_stages(s, h, (s1, s2), keeps=(0, 3))
    alone = search.fit_stages(s, one.take(want, {k: v[want] for k, v in one.params.items()}), (s2,))
    assert pruned.per_person == 3 < H and "prune_stage2" in s.timings
    for k in alone.params:
        assert torch.equal(pruned.params[k], alone.params[k])
    assert torch.equal(pruned.energy, alone.energy)


def test_gravity_fades_for_a_person_lying_across_the_image(body):
    """The gravity prior's per-person weight: 1 upright, 0 for a torso across the image."""
    import numpy as np

    from smplify.fitting.config import FitConfig
    from smplify.fitting.problem import gravity_weight, prepare_problem
    from smplify.keypoints import Keypoints2D
    from smplify.keypoints.layouts import get_layout

    w = gravity_weight(torch.deg2rad(torch.tensor([0.0, 30.0, -60.0, 75.0, -90.0, 180.0])), (60.0, 90.0))
    assert torch.allclose(w, torch.tensor([1.0, 1.0, 1.0, 0.5, 0.0, 0.0]))
    cfg = FitConfig()
    cam, kp = _coco_person(body)
    # the same person turned 90 degrees in the image (about the image centre)
    c = np.array([cam.cx, cam.cy])
    xy = kp.xy - c
    lying = Keypoints2D("coco17", np.stack([-xy[:, 1], xy[:, 0]], 1) + c, kp.conf)
    prob = prepare_problem(body, [kp, lying], [cam, cam], cfg, "coco17", (0.0, 180.0))
    gw = prob.data["gravity_weight"]
    assert gw[:2].tolist() == [1.0, 1.0] and float(gw[2:].max()) < 0.05
    assert math.isclose(float(prob.data["scale"][0]), float(prob.data["scale"][2]), rel_tol=1e-5)
    # a missing hip and shoulder do not hide that the person lies: the axis falls back on the
    # visible ones (right hip -> right shoulder, ~80 degrees here)
    from smplify.fitting.init import torso_roll

    conf = kp.conf.copy()
    conf[[5, 11]] = 0.0  # left shoulder, left hip
    lying2 = Keypoints2D("coco17", lying.xy, conf)
    assert abs(torso_roll(lying2.xy, conf, get_layout("coco17").joints)) > math.radians(75)
    prob = prepare_problem(body, [lying2], [cam], cfg, "coco17", (0.0,))
    assert float(prob.data["gravity_weight"][0]) < 0.4


def test_winners_stopped_at_the_cap_are_polished_to_convergence(body):
    """A winner whose last stage hit ``max_iters`` continues it (``polish_iters``): lower energy,
    the returned energy is that of the returned parameters, and polishing off changes nothing."""
    from smplify.fitting.config import FitConfig, apply_overrides
    from smplify.fitting.core import stage_energy
    from smplify.fitting.fitter import fit_selected
    from smplify.fitting.terms import build_priors

    cfg = apply_overrides(FitConfig(), ["stages.3.max_iters=2", "hypotheses.retrieved=0",
                                        "hypotheses.depth_search=0", "hypotheses.pose_inits=1",
                                        "hypotheses.stage_keep=0", "optimizer.polish_iters=40"])
    # the height prior is linearised where each stage starts, so the energy re-evaluated at the
    # end differs from the polish's own by the linearisation (0.3 %): off here
    cfg = cfg.replace(stages=tuple(st.with_weights(height=0.0) for st in cfg.stages))
    cam, kp = _coco_person(body, offset_px=2.0)
    off = fit_selected(body, [kp], [cam], apply_overrides(cfg, ["optimizer.polish_iters=0"]), "coco17")
    on = fit_selected(body, [kp], [cam], cfg, "coco17")
    assert "polish" not in off.timings and "polish" in on.timings
    b = int(on.best[0])
    e_off, e_on = float(off.hyp_energy[0, b]), float(on.hyp_energy[0, b])
    assert int(off.best[0]) == b and e_on < e_off
    # the returned energy is the returned parameters' (stage 4's weights), and they are the winner's row
    for k in on.params:
        assert torch.equal(on.params[k][0], on.hyp_params[k][b])
    prob = on.problem.take(torch.tensor([b]), {k: v[:1] for k, v in on.params.items()})
    e = stage_energy(body, prob, cfg.without_camera(), build_priors(body, cfg.priors), cfg.stages[-1])
    assert float(e[0]) == pytest.approx(e_on, rel=1e-3)  # float32, shape through its logit


def test_corpus_bank_from_disk_is_the_computed_one(body, tmp_path, monkeypatch):
    """The bank's keypoints are kept on disk between processes: a second process (here the
    per-model cache cleared) reads the same floats, and another layout gets its own file."""
    from smplify.fitting import retrieval
    from smplify.fitting.model_cache import per_model

    monkeypatch.setenv("SMPLIFY_CACHE_DIR", str(tmp_path))
    for k in [k for k in per_model(body) if k[0] == "corpus_bank"]:
        per_model(body).pop(k)
    a = retrieval.corpus_bank(body, "coco17_feet", max_poses=200, seed=3)
    if a is None:
        pytest.skip("no pose corpus")
    files = list((tmp_path / "tables").glob("corpus_bank-*"))
    assert len(files) == 1
    per_model(body).pop(("corpus_bank", "coco17_feet", 200, 3))
    b = retrieval.corpus_bank(body, "coco17_feet", max_poses=200, seed=3)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    retrieval.corpus_bank(body, "blazepose33", max_poses=200, seed=3)
    assert len(list((tmp_path / "tables").glob("corpus_bank-*"))) == 2
    files[0].write_bytes(b"garbage")                    # a damaged file: computed again
    per_model(body).pop(("corpus_bank", "coco17_feet", 200, 3))
    c = retrieval.corpus_bank(body, "coco17_feet", max_poses=200, seed=3)
    assert torch.equal(a[1], c[1])
