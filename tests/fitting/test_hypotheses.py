"""Starting-point machinery: yaw rotations, limb depth flips, corpus retrieval."""

import math

import pytest
import torch

from smplify.camera import Camera, project_points
from smplify.fitting.fitter import facing_direction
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
    pytest.importorskip("smplify.priors.corpus")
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
