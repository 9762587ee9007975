"""smplify.fitting.face_solve: the Gauss-Newton solve of the face units and the head's rows on
the face points, the rest of the body held."""

from __future__ import annotations

import pytest
import torch

from smplify.body import load_body_model
from smplify.fitting.blocks import head_rows
from smplify.fitting.config import FitConfig
from smplify.fitting.face_solve import solve_face
from smplify.fitting.init import part_classes
from smplify.fitting.problem import FitProblem, choose_fit_layout
from smplify.keypoints import get_layout

LAYOUT = "blazepose33_hands_face468"


@pytest.fixture(scope="module")
def scene():
    """Two heads 1.2 m from the camera with known units and head rows, their noise-free pixels, and
    a problem that starts from neutral units and a head 3 degrees off."""
    from smplify.camera import project_points

    hf = load_body_model("anny-hands-face")
    layout = choose_fit_layout(hf, LAYOUT)
    B = 2
    truth = hf.zero_params(B)
    truth["transl"] = torch.tensor([[0.0, -0.6, 1.2], [0.05, -0.6, 1.3]])
    truth["global_orient"] = torch.tensor([[3.1416, 0.0, 0.0], [3.1416, 0.3, 0.0]])  # facing the camera
    names = list(hf.face_unit_names)
    units = torch.zeros(B, len(names))
    units[0, names.index("jawOpen")], units[0, names.index("mouthSmileLeft")] = 0.6, 0.4
    units[1, names.index("eyeBlinkRight")], units[1, names.index("browInnerUp")] = 0.7, 0.5
    truth["face_units"] = units
    K = torch.tensor([[1000.0, 0, 640], [0, 1000.0, 480], [0, 0, 1]]).expand(B, 3, 3)
    out = hf(truth["pose"], truth["shape"], truth["global_orient"], truth["transl"], layout=layout, face_units=units)
    target = project_points(out.keypoints, K)
    cls = torch.as_tensor(part_classes(get_layout(layout).joints))[None].expand(B, -1)
    init = {k: v.clone() for k, v in truth.items()}
    init["face_units"] = torch.zeros_like(units)
    rows = head_rows(hf)
    init["pose"][:, rows[-1]] += torch.tensor([0.05, -0.04, 0.03])
    data = {"target": target, "conf": (cls == 2).float(), "joint_class": cls, "K": K.clone(),
            "scale": torch.full((B,), 600.0)}
    return hf, FitProblem(layout, data, init), truth, rows


def _face_px(hf, prob, params):
    from smplify.camera import project_points

    out = hf(params["pose"], params["shape"], params["global_orient"], params["transl"], layout=prob.layout,
             face_units=params["face_units"])
    err = (project_points(out.keypoints, prob.data["K"]) - prob.data["target"]).norm(dim=-1)
    return err[prob.data["joint_class"] == 2].mean()


def test_the_units_move_to_the_truth_and_the_body_is_held(scene):
    hf, prob, truth, rows = scene
    free = torch.ones(len(hf.face_unit_names), dtype=torch.bool)
    got = solve_face(hf, prob, FitConfig(), free)
    start = (prob.init["face_units"] - truth["face_units"]).abs().max()
    assert (got["face_units"] - truth["face_units"]).abs().max() < 0.6 * start
    names = list(hf.face_unit_names)
    assert float(got["face_units"][0, names.index("jawOpen")]) > 0.5  # truth 0.6
    assert float(got["face_units"][1, names.index("eyeBlinkRight")]) > 0.5  # truth 0.7
    assert _face_px(hf, prob, got) < 0.25 * _face_px(hf, prob, prob.init)
    others = [r for r in range(truth["pose"].shape[1]) if r not in rows]
    assert torch.equal(got["pose"][:, others], prob.init["pose"][:, others])  # the body is held
    assert float(got["face_units"].min()) >= 0.0 and float(got["face_units"].max()) <= 1.0


def test_units_left_out_of_the_solve_stay_put(scene):
    hf, prob, truth, _ = scene
    names = list(hf.face_unit_names)
    free = torch.tensor([n != "jawOpen" for n in names])
    got = solve_face(hf, prob, FitConfig(), free)
    assert float(got["face_units"][0, names.index("jawOpen")]) == 0.0
    assert float(got["face_units"][1, names.index("eyeBlinkRight")]) > 0.5


def test_no_face_points_no_change(scene):
    hf, prob, _, _ = scene
    blind = prob.with_data(conf=torch.zeros_like(prob.data["conf"]))
    got = solve_face(hf, blind, FitConfig(), torch.ones(len(hf.face_unit_names), dtype=torch.bool))
    for k, v in prob.init.items():
        assert torch.equal(got[k], v)


def test_the_shape_is_solved_unless_the_problems_share_one(scene):
    """The face's proportions follow the shape: a shape off at the start comes closer to the
    truth, except in problems that share one shape (a video window), where it is held."""
    hf, prob, truth, _ = scene
    init = dict(prob.init)
    init["shape"] = truth["shape"] + 0.1
    off = FitProblem(prob.layout, prob.data, init)
    free = torch.ones(len(hf.face_unit_names), dtype=torch.bool)
    got = solve_face(hf, off, FitConfig(), free)
    err = (got["shape"] - truth["shape"]).abs()
    age = hf.shape_names.index("age")  # what a face shows best (0.1 -> 0.03; others barely move)
    assert float(err[:, age].max()) < 0.05 and float(err.max()) < 0.12
    shared = FitProblem(prob.layout, prob.data, init, 2, True)
    assert torch.equal(solve_face(hf, shared, FitConfig(), free)["shape"], init["shape"])
    held = solve_face(hf, off, FitConfig(), free, shape_ridge=None)
    assert torch.equal(held["shape"], init["shape"])


def test_the_face_own_shape_offset_frees_the_units_from_the_body_shape(scene):
    """A body whose shape is off draws the face with the wrong proportions; held, the units take
    up the difference. With the face's own shape offset (``identity_ridge``) they come closer to
    the truth, and neither the body's shape nor its other rows move."""
    hf, prob, truth, rows = scene
    init = dict(prob.init)
    init["shape"] = truth["shape"].clone()
    init["shape"][:, hf.shape_names.index("age")] += 0.15
    off = FitProblem(prob.layout, prob.data, init)
    free = torch.ones(len(hf.face_unit_names), dtype=torch.bool)
    held = solve_face(hf, off, FitConfig(), free, iters=8, shape_ridge=None)
    own = solve_face(hf, off, FitConfig(), free, iters=8, shape_ridge=None, identity_ridge=1.0)
    err = lambda p: float((p["face_units"] - truth["face_units"]).abs().mean())  # noqa: E731
    assert err(own) < 0.7 * err(held)
    assert torch.equal(own["shape"], init["shape"])
    others = [r for r in range(truth["pose"].shape[1]) if r not in rows]
    assert torch.equal(own["pose"][:, others], init["pose"][:, others])
