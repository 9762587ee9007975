"""The silhouette term on rendered anny bodies, where the truth is known: it is lowest at the
rendered body and falls as a body approaches it, its gradients are finite and lead there, the
posed surface subset is the full mesh's, and a person without a usable mask fits without it
(with a warning) exactly as with no mask."""

import numpy as np
import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.fitting.silhouette_rows import (SilhouetteTarget, image_targets, silhouette_rows, with_silhouette,
                                            without_silhouette)
from smplify.fitting.surface_points import posed_surface, surface_ids
from smplify.fitting.terms.silhouette import SURFACE_SAMPLES, image_normals, silhouette_energy
from smplify.keypoints import Keypoints2D, PersonMask

CAM = Camera(900.0, 900.0, 320.0, 320.0, 640, 640)


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def _params(body, arm=0.0, dx=0.0, shape=0.0):
    """An upright body 3 m in front of the camera (``+y`` down); ``arm`` radians of the left arm's raise,
    ``dx`` metres to the side, ``shape`` added to every shape coefficient."""
    p = body.zero_params(1)
    p["transl"] = torch.tensor([[dx, 0.0, 3.0]])
    p["global_orient"] = torch.tensor([[np.pi, 0.0, 0.0]])
    p["shape"] = p["shape"] + shape
    j = list(body.joint_names).index("LeftArm")
    p["pose"][0, j - 1, 2] = arm
    return p


def _render(body, p) -> tuple[np.ndarray, Keypoints2D]:
    """The ``(H, W)`` bool silhouette of the body ``p`` under :data:`CAM`, and its coco17 keypoints."""
    from smplify.render.software_renderer import rasterize

    with torch.no_grad():
        out = body(**p, vertices=True, layout="coco17")
    K = CAM.K_tensor()
    uv = project_points(out.vertices[0], K).double().numpy()
    frag = rasterize(uv, out.vertices[0, :, 2].double().numpy(), body.faces.numpy(), CAM.width, CAM.height)
    sil = np.zeros((CAM.height, CAM.width), bool)
    sil[frag.ys, frag.xs] = True
    kp = project_points(out.keypoints[0], K).numpy()
    return sil, Keypoints2D("coco17", kp, np.ones(len(kp), np.float32))


def _energy(body, p, rows, scale):
    """``(1,)`` the term's energy (weight 1) of the body ``p`` against ``rows``."""
    ids = surface_ids(body, SURFACE_SAMPLES)
    out = body(**p)
    pts, n = posed_surface(body, p, out, ids)
    K = CAM.K_tensor()[None]
    data = {**rows, "K": K, "scale": torch.tensor([scale])}
    return silhouette_energy(project_points(pts, K), image_normals(pts, n, K), data)


@pytest.fixture(scope="module")
def scene(body):
    truth = _params(body, arm=1.0)
    sil, kp = _render(body, truth)
    kp = kp.with_mask(PersonMask.from_full(sil.astype(np.float32), "render"))
    rows = silhouette_rows([SilhouetteTarget(kp.mask)], [kp])
    scale = float(np.ptp(kp.xy, axis=0).max())
    return truth, rows, scale, kp


def test_the_energy_falls_as_the_body_matches_the_mask(body, scene):
    _, rows, scale, _ = scene
    with torch.no_grad():
        e = [float(_energy(body, _params(body, arm=a), rows, scale)) for a in (0.0, 0.35, 0.7, 1.0)]
        wide = float(_energy(body, _params(body, arm=1.0, shape=0.8), rows, scale))
        moved = float(_energy(body, _params(body, arm=1.0, dx=0.08), rows, scale))
    assert e[0] > e[1] > e[2] > e[3], e
    assert e[3] < 0.1 * e[0]
    assert wide > 2 * e[3] and moved > 2 * e[3], (wide, moved, e[3])


def test_a_body_inside_the_mask_must_cover_it(body, scene):
    import cv2

    truth, rows, scale, kp = scene
    fat = cv2.dilate(kp.mask.full().astype(np.uint8), np.ones((21, 21), np.uint8)).astype(np.float32)
    wider = silhouette_rows([SilhouetteTarget(PersonMask.from_full(fat))], [kp])     # 10 px all round
    with torch.no_grad():
        assert float(_energy(body, truth, wider, scale)) > 3 * float(_energy(body, truth, rows, scale))


def test_the_gradients_are_finite_and_lead_to_the_mask(body, scene):
    _, rows, scale, _ = scene
    p = _params(body, arm=1.0, dx=0.06)
    p["transl"].requires_grad_(True)
    p["pose"].requires_grad_(True)
    e = _energy(body, p, rows, scale)
    e.sum().backward()
    for g in (p["transl"].grad, p["pose"].grad):
        assert torch.isfinite(g).all()
    assert float(p["transl"].grad[0, 0]) > 0          # moving back towards x = 0 lowers it
    with torch.no_grad():
        step = {**p, "transl": p["transl"] - 1e-4 * p["transl"].grad / p["transl"].grad.norm()}
        assert float(_energy(body, step, rows, scale)) < float(e)


def test_a_person_without_a_mask_costs_nothing_beside_one_with(body, scene):
    _, _, scale, kp = scene
    rows = silhouette_rows([SilhouetteTarget(kp.mask), None], [kp, kp])
    p = {k: v.repeat(2, *[1] * (v.dim() - 1)).clone() for k, v in _params(body, arm=0.5).items()}
    p["transl"].requires_grad_(True)
    out = body(**p)
    pts, n = posed_surface(body, p, out, surface_ids(body, SURFACE_SAMPLES))
    K = CAM.K_tensor()[None].expand(2, 3, 3)
    e = silhouette_energy(project_points(pts, K), image_normals(pts, n, K),
                          {**rows, "K": K, "scale": torch.tensor([scale, scale])})
    e.sum().backward()
    assert float(e[0].detach()) > 0 and float(e[1].detach()) == 0
    assert torch.isfinite(p["transl"].grad).all() and float(p["transl"].grad[1].abs().max()) == 0


def test_occluders_excuse_what_they_hide(body, scene):
    truth, _, scale, kp = scene
    half = np.zeros((CAM.height, CAM.width), bool)
    half[:, CAM.width // 2:] = True                    # someone in front, over the right half
    plain = silhouette_rows([SilhouetteTarget(kp.mask)], [kp])
    hidden = silhouette_rows([SilhouetteTarget(kp.mask, half)], [kp])
    with torch.no_grad():
        moved = _params(body, arm=1.0, dx=0.15)         # to the right: into the occluded half
        assert float(_energy(body, moved, hidden, scale)) < 0.7 * float(_energy(body, moved, plain, scale))


def test_the_surface_subset_is_the_posed_mesh(body):
    p = _params(body, arm=0.7, shape=0.3)
    p["pose"][0, 3] = torch.tensor([0.3, -0.2, 0.1])
    ids = surface_ids(body, 64)
    with torch.no_grad():
        full = body(**p, vertices=True)
        pts, n = posed_surface(body, p, full, ids)
        pts2, _ = posed_surface(body, p, type(full)(joints=full.joints, keypoints=full.keypoints), ids)
    assert torch.allclose(pts[0], full.vertices[0, ids], atol=1e-5)
    assert torch.allclose(pts2, pts, atol=1e-5)                 # without the forward's skinning too
    assert torch.allclose(n.norm(dim=-1), torch.ones(1, 64), atol=1e-4)


def test_unusable_masks_are_named_and_left_out(scene):
    *_, kp = scene
    small = PersonMask.from_full(np.ones((100, 100), np.float32))
    empty = PersonMask.from_full(np.zeros((CAM.height, CAM.width), np.float32))
    people = [kp, kp.with_mask(small), kp.with_mask(empty), kp.with_mask(None)]
    targets, notes = image_targets(people, (CAM.height, CAM.width))
    assert [t is not None for t in targets] == [True, False, False, False]
    assert notes[0] is None and notes[3] is None
    assert "100x100" in notes[1] and "640x640" in notes[1] and "empty" in notes[2]
    assert targets[0].occluders is None                 # the others have no usable mask
    assert silhouette_rows([None, None], people[:2]) is None


def test_a_fit_without_a_usable_mask_is_the_fit_without_one(body, scene):
    from smplify.fitting.config import FitConfig, HypothesesConfig, PriorConfig
    from smplify.fitting.fitter import fit_people

    *_, kp = scene
    fast = with_silhouette(FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False),
                                     hypotheses=HypothesesConfig((0.0,))))
    plain = fit_people(body, [kp.with_mask(None)], CAM, fast).people[0]
    bad = fit_people(body, [kp.with_mask(PersonMask.from_full(np.ones((10, 10), np.float32)))], CAM, fast).people[0]
    assert any("silhouette term off" in w and "10x10" in w for w in bad.quality.warnings)
    assert not any("silhouette" in w for w in plain.quality.warnings)
    for k, v in plain.params().items():
        assert np.array_equal(np.asarray(v), np.asarray(bad.params()[k])), k
    off = fit_people(body, [kp.with_mask(PersonMask.from_full(np.ones((10, 10), np.float32)))], CAM,
                     without_silhouette(fast)).people[0]
    assert not any("silhouette" in w for w in off.quality.warnings)      # not asked for: nothing to say


def test_the_term_is_asked_for_and_weighs_in_its_own_stage():
    import argparse

    from smplify.cli.fit_flags import add_fit_arguments, config_from_args
    from smplify.fitting.config import FitConfig

    ap = argparse.ArgumentParser()
    add_fit_arguments(ap)
    for cfg in (FitConfig(), config_from_args(ap.parse_args([]))):
        assert all(st.weights.get("silhouette", 0.0) == 0 for st in cfg.stages)
        assert cfg.silhouette_stages == ()
    cfg = config_from_args(ap.parse_args(["--silhouette"]))
    assert all(st.weights.get("silhouette", 0.0) == 0 for st in cfg.stages)   # the search is the plain one
    (st,) = cfg.silhouette_stages
    assert st.weights["silhouette"] > 0 and "shape" in st.optimize and "pose" in st.optimize
    assert without_silhouette(cfg).silhouette_stages == ()


def _fitted_iou(body, fit, mask: np.ndarray) -> float:
    with torch.no_grad():
        p = {k: torch.as_tensor(v)[None] for k, v in fit.params().items()}
    sil, _ = _render(body, p)
    return float((sil & mask).sum() / (sil | mask).sum())


def test_the_silhouette_stage_refits_the_winner_towards_the_mask(body, scene):
    """The stage runs after the search on the winner only: the search's hypotheses and their
    ranking are those of the fit without it, and the winner's silhouette moves towards the mask."""
    from smplify.fitting.config import FitConfig, HypothesesConfig, PriorConfig
    from smplify.fitting.fitter import fit_people

    *_, kp = scene
    sil, _ = _render(body, _params(body, arm=1.0, shape=0.4))        # the mask of a fuller body
    kp = kp.with_mask(PersonMask.from_full(sil.astype(np.float32), "render"))
    fast = FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False), hypotheses=HypothesesConfig((0.0, 180.0)))
    d_on, d_off = {}, {}
    on = fit_people(body, [kp], CAM, with_silhouette(fast), diagnostics=d_on).people[0]
    off = fit_people(body, [kp], CAM, fast, diagnostics=d_off).people[0]
    assert d_on[0]["best"] == d_off[0]["best"]
    assert np.array_equal(d_on[0]["hyp_energy"], d_off[0]["hyp_energy"])
    assert not np.array_equal(on.params()["pose"], off.params()["pose"])
    mask = kp.mask.binary()
    ious = [_fitted_iou(body, p, mask) for p in (on, off)]
    assert ious[0] > ious[1], ious




def test_the_joint_anchor_holds_the_joints_but_not_the_body_as_a_whole(body):
    """Zero at the anchor and wherever the body is moved as a whole; it grows as a limb moves away
    from where the anchor put it, and its gradient turns the limb back."""
    from types import SimpleNamespace

    from smplify.fitting.terms.joint_anchor import JointAnchor

    p0 = _params(body, arm=0.5)
    with torch.no_grad():
        anchor = body(**p0).joints

    def energy(p):
        return JointAnchor().energy(SimpleNamespace(out=body(**p), data={"anchor_joints": anchor}), 1.0)

    assert float(energy(p0)) < 1e-8
    assert float(energy(_params(body, arm=0.5, dx=0.4))) < 1e-6
    e = [float(energy(_params(body, arm=a))) for a in (0.5, 0.6, 0.8)]
    assert 0.0 <= e[0] < e[1] < e[2]
    p = _params(body, arm=0.8)
    p["pose"].requires_grad_(True)
    energy(p).sum().backward()
    j = list(body.joint_names).index("LeftArm")
    assert float(p["pose"].grad[0, j - 1, 2]) > 0


def test_build_candidates_cover_the_build_grid_own_shape_first(body):
    from smplify.fitting.silhouette_rows import BUILD_NAMES, BUILD_VALUES, build_candidates

    shape = body.zero_params(2)["shape"] + torch.tensor([[0.1], [-0.1]])
    out = build_candidates(body, shape)
    C = (len(BUILD_VALUES) + 1) ** len(BUILD_NAMES)
    assert out.shape == (2 * C, shape.shape[1])
    assert torch.equal(out[0], shape[0]) and torch.equal(out[C], shape[1])
    idx = [body.shape_names.index(n) for n in BUILD_NAMES]
    others = [i for i in range(shape.shape[1]) if i not in idx]
    assert torch.equal(out[:C][:, others], shape[:1, others].expand(C, -1))
    seen = {tuple(round(float(v), 4) for v in row[idx]) for row in out[:C]}
    assert len(seen) == C and (1.0, 1.0) in seen


def _build_fit(body, kp, mask_params):
    from smplify.fitting.config import FitConfig, HypothesesConfig, PriorConfig
    from smplify.fitting.fitter import fit_people

    sil, _ = _render(body, mask_params)
    kp = kp.with_mask(PersonMask.from_full(sil.astype(np.float32), "render"))
    fast = FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False), hypotheses=HypothesesConfig((0.0, 180.0)))
    fit = fit_people(body, [kp], CAM, with_silhouette(fast)).people[0]
    return np.array([fit.shape[body.shape_names.index(n)] for n in ("muscle", "weight")])


def test_the_silhouette_stage_gives_a_heavier_mask_a_heavier_build(body, scene):
    """A mask rendered from a body of the same skeleton at full muscle and weight is fitted with a
    heavier build than the same body's default-build mask (the term's gradient alone does not move them)."""
    *_, kp = scene
    heavy = _params(body, arm=1.0)
    for n in ("muscle", "weight"):
        heavy["shape"][0, body.shape_names.index(n)] = 1.0
    b_heavy = _build_fit(body, kp, heavy)
    b_plain = _build_fit(body, kp, _params(body, arm=1.0))
    assert b_heavy.min() > 0.7, b_heavy
    assert b_plain.max() < 0.7, b_plain
