"""The 3D cue (bone_directions): rows made from people's 3D points, the depth-tilt energy, and a
fit whose forearm depth follows the cue where the 2D cannot tell."""

import dataclasses

import numpy as np
import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.fitting.config import FitConfig, HypothesesConfig, PriorConfig
from smplify.fitting.core import stage_energy
from smplify.fitting.objective import build_priors
from smplify.fitting.problem import prepare_problem
from smplify.fitting.terms.bone_directions import CUE_BONES, bone_index, ray_rotation
from smplify.keypoints import Keypoints2D, Keypoints3D

CAM = Camera(1000.0, 1000.0, 480.0, 640.0, 960, 1280)


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def _posed(body, elbow_z: float):
    """blazepose33 keypoints (camera metres) of a body 4 m away whose left forearm points
    ``elbow_z`` (+ away from the camera, - towards it) by bending the elbow."""
    from smplify.fitting.init import yaw_rotvec

    z = body.zero_params(1)
    pose = z["pose"].clone()
    j = body.joint_names.index("LeftForeArm") - 1
    pose[0, j] = torch.tensor([0.0, 0.0, 0.0])
    pose[0, j, 0] = 1.2 * elbow_z   # about the model x axis: the forearm swings forward / back
    with torch.no_grad():
        out = body(pose, z["shape"], yaw_rotvec(0.0)[None], torch.tensor([[0.0, 0.0, 4.0]]), layout="blazepose33")
    return out.keypoints[0].numpy(), pose


def _person(xyz, cue_xyz=None, frame="camera_axes"):
    uv = project_points(torch.as_tensor(xyz), torch.as_tensor(CAM.K(), dtype=torch.float32)).numpy()
    p3 = None if cue_xyz is None else Keypoints3D("blazepose33", cue_xyz - cue_xyz[23:25].mean(0), np.ones(33),
                                                  frame=frame)
    return Keypoints2D("blazepose33", uv, np.ones(33), points3d=p3)


FAST = FitConfig(priors=PriorConfig(pose_prior="l2", capsules=False), hypotheses=HypothesesConfig((0.0,)))


def test_rows_only_from_usable_cues(body):
    xyz, _ = _posed(body, 1.0)
    with_cue = prepare_problem(body, [_person(xyz, xyz)], [CAM], FAST, "blazepose33", (0.0, 90.0))
    assert with_cue.data["cue_dir"].shape == (2, len(CUE_BONES), 3)
    assert torch.allclose(with_cue.data["cue_dir"].norm(dim=-1), torch.ones(2, len(CUE_BONES)), atol=1e-5)
    for people in ([_person(xyz)], [_person(xyz, xyz, frame="unknown")]):
        assert "cue_dir" not in prepare_problem(body, people, [CAM], FAST, "blazepose33", (0.0,)).data
    # one person with a cue, one without: the second's rows are there with confidence 0
    both = prepare_problem(body, [_person(xyz, xyz), _person(xyz)], [CAM, CAM], FAST, "blazepose33", (0.0,))
    assert float(both.data["cue_conf"][0].sum()) > 10 and float(both.data["cue_conf"][1].sum()) == 0


def test_ray_rotation_turns_the_axis_onto_the_ray():
    R = ray_rotation(CAM.K(), np.array([900.0, 100.0]))
    ray = np.linalg.solve(CAM.K(), [900.0, 100.0, 1.0])
    assert np.allclose(R @ [0, 0, 1], ray / np.linalg.norm(ray), atol=1e-9)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.allclose(ray_rotation(CAM.K(), np.array([480.0, 640.0])), np.eye(3))


def test_energy_counts_a_depth_flip_and_the_torso_stage_ignores_limbs(body):
    xyz, pose = _posed(body, 1.0)
    flipped, _ = _posed(body, -1.0)
    prob = prepare_problem(body, [_person(xyz, xyz), _person(xyz, flipped)], [CAM, CAM], FAST, "blazepose33", (0.0,))
    init = {k: v.clone() for k, v in prob.init.items()}
    init["pose"] = pose.expand(2, -1, -1).clone()
    init["global_orient"] = torch.zeros(2, 3)
    from smplify.fitting.init import yaw_rotvec

    init["global_orient"] = yaw_rotvec(0.0)[None].expand(2, -1).clone()
    z = body.zero_params(1)
    with torch.no_grad():
        root = body(pose, z["shape"], init["global_orient"][:1], torch.zeros(1, 3), layout="blazepose33")
    init["transl"] = torch.tensor([[0.0, 0.0, 4.0]]).expand(2, -1).clone()
    prob = prob.with_init(init)
    priors = build_priors(body, FAST.priors)
    stage = dataclasses.replace(FAST.stages[-1], weights={"reprojection": 0.0, "pose_prior": 0.0, "shape_prior": 0.0,
                                                          "bending": 0.0, "bone_directions": 1.0})
    e = stage_energy(body, prob, FAST.without_camera(), priors, stage)
    assert float(e[0]) < 1e-3 and float(e[1]) > 0.2   # the cue's forearm points the other way
    torso = dataclasses.replace(stage, torso_only=True)
    e_t = stage_energy(body, prob, FAST.without_camera(), priors, torso)
    assert abs(float(e_t[1] - e_t[0])) < 1e-3
    assert root.keypoints.shape[1] == 33


def test_layout_without_feet_compares_what_it_has():
    _, _, present = bone_index("h36m17")
    names = [b for b, ok in zip(CUE_BONES, present) if not ok]
    assert names == [("left_ankle", "left_foot_index"), ("right_ankle", "right_foot_index")]


def test_a_users_3d_file_reaches_the_people(tmp_path):
    import json

    from smplify.api import _attach_points3d

    xyz = np.random.default_rng(0).normal(size=(17, 3)).round(3).tolist()
    f = tmp_path / "lifted.json"
    f.write_text(json.dumps({"format": "smplify-keypoints3d", "version": 1, "layout": "coco17", "frame": "camera_axes",
                             "units": "m", "images": {"photo.jpg": [{"xyz": xyz}]}}))
    people = [Keypoints2D("coco17", np.zeros((17, 2)), np.ones(17))]
    got = _attach_points3d(people, f, "/some/where/photo.jpg")
    assert got[0].points3d is not None and got[0].points3d.source == "file"
    assert np.allclose(got[0].points3d.xyz, xyz, atol=1e-5)
    assert _attach_points3d(people, f, "other.jpg")[0].points3d is None


def test_people_source_attaches_a_users_3d_file_per_image(tmp_path):
    """``api.people_source(points3d=FILE)`` (the batched photo path): the file is read once and
    each image's people get that image's entries; an image it does not list keeps none."""
    import json

    from smplify.api import people_source

    xyz = np.random.default_rng(1).normal(size=(17, 3)).round(3).tolist()
    f = tmp_path / "lifted.json"
    f.write_text(json.dumps({"format": "smplify-keypoints3d", "version": 1, "layout": "coco17", "frame": "camera_axes",
                             "units": "m", "images": {"photo.jpg": [{"xyz": xyz}]}}))
    source = people_source(keypoints=[Keypoints2D("coco17", np.zeros((17, 2)), np.ones(17))], points3d=f)()
    img = np.zeros((4, 4, 3), np.uint8)
    got = source(img, "/some/where/photo.jpg")
    assert got[0].points3d is not None and np.allclose(got[0].points3d.xyz, xyz, atol=1e-5)
    assert source(img, "/some/where/other.jpg")[0].points3d is None
