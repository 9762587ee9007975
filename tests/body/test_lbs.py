"""Pure LBS functions against a direct 4x4-matrix reference, plus float64 gradchecks."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from smplify.body.lbs import (axis_angle_to_rotmat, forward_kinematics, kinematic_levels,
                              pose_blend, pose_features, regress_joints, shape_blend, skin_points)

PARENTS = np.array([-1, 0, 1, 2, 0, 4, 1])  # a small tree with two branches


def _reference_fk(rotvecs: np.ndarray, joints: np.ndarray, parents: np.ndarray):
    """World 4x4 transforms by walking the chain one joint at a time."""
    world = []
    for j, p in enumerate(parents):
        local = np.eye(4)
        local[:3, :3] = Rotation.from_rotvec(rotvecs[j]).as_matrix()
        local[:3, 3] = joints[j] - (joints[p] if p >= 0 else 0.0)
        world.append(local if p < 0 else world[p] @ local)
    return np.stack(world)


def test_kinematic_levels_group_by_depth():
    plan = kinematic_levels(PARENTS)
    blocks = [plan.order[a:b].tolist() for a, b in plan.bounds]
    assert blocks == [[0], [1, 4], [2, 5, 6], [3]]
    assert [p.tolist() for p in plan.parent_pos] == [[0, 0], [0, 1, 0], [0]]
    assert (plan.order[plan.inverse] == np.arange(len(PARENTS))).all()


def test_forward_kinematics_matches_chain_reference():
    rng = np.random.default_rng(1)
    b, nj = 3, len(PARENTS)
    rotvecs = rng.normal(0, 0.8, (b, nj, 3))
    joints = rng.normal(0, 0.3, (b, nj, 3))
    rot = axis_angle_to_rotmat(torch.tensor(rotvecs))
    posed, srot, stransl = forward_kinematics(rot, torch.tensor(joints), kinematic_levels(PARENTS))
    for i in range(b):
        world = _reference_fk(rotvecs[i], joints[i], PARENTS)
        np.testing.assert_allclose(posed[i].numpy(), world[:, :3, 3], atol=1e-12)
        np.testing.assert_allclose(srot[i].numpy(), world[:, :3, :3], atol=1e-12)
        # the skinning transform maps each rest joint to its posed position
        mapped = (srot[i] @ torch.tensor(joints[i])[..., None]).squeeze(-1) + stransl[i]
        np.testing.assert_allclose(mapped.numpy(), world[:, :3, 3], atol=1e-12)


def test_skin_points_blends_transforms_linearly():
    rng = np.random.default_rng(2)
    nj, n = len(PARENTS), 20
    rotvecs = rng.normal(0, 0.5, (1, nj, 3))
    joints = rng.normal(0, 0.3, (1, nj, 3))
    pts = rng.normal(0, 0.5, (1, n, 3))
    w = rng.random((n, nj))
    w /= w.sum(1, keepdims=True)
    _, srot, stransl = forward_kinematics(axis_angle_to_rotmat(torch.tensor(rotvecs)), torch.tensor(joints),
                                          kinematic_levels(PARENTS))
    out = skin_points(torch.tensor(pts), torch.tensor(w), srot, stransl)[0].numpy()
    world = _reference_fk(rotvecs[0], joints[0], PARENTS)
    expected = np.zeros((n, 3))
    for j in range(nj):
        a = world[j].copy()
        a[:3, 3] -= a[:3, :3] @ joints[0, j]
        expected += w[:, j:j + 1] * (pts[0] @ a[:3, :3].T + a[:3, 3])
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_blend_shapes_and_features():
    rng = np.random.default_rng(3)
    vt = torch.tensor(rng.normal(size=(5, 3)))
    sd = torch.tensor(rng.normal(size=(4, 5, 3)))  # (S, N, 3)
    betas = torch.tensor(rng.normal(size=(2, 4)))
    expected = vt + torch.einsum("snc,bs->bnc", sd, betas)
    torch.testing.assert_close(shape_blend(vt, sd, betas), expected)
    rot = axis_angle_to_rotmat(torch.zeros(2, 4, 3, dtype=torch.float64))
    feats = pose_features(rot)
    assert feats.shape == (2, 27) and feats.abs().max() == 0
    rot = axis_angle_to_rotmat(torch.tensor(rng.normal(size=(1, 4, 3))))
    feats = pose_features(rot)
    torch.testing.assert_close(feats[0, 9:18].view(3, 3), rot[0, 2] - torch.eye(3, dtype=torch.float64))
    pd = torch.tensor(rng.normal(size=(27, 5, 3)))
    torch.testing.assert_close(pose_blend(pd, feats), torch.einsum("pnc,bp->bnc", pd, feats))
    reg = torch.tensor(rng.random((2, 5)))
    torch.testing.assert_close(regress_joints(reg, vt[None]), (reg @ vt)[None])


def test_gradcheck_fk_and_skinning_float64():
    rng = np.random.default_rng(4)
    nj, n = len(PARENTS), 6
    joints = torch.tensor(rng.normal(0, 0.3, (1, nj, 3)), requires_grad=True)
    pts = torch.tensor(rng.normal(0, 0.3, (1, n, 3)))
    w = torch.tensor(rng.dirichlet(np.ones(nj), n))
    levels = kinematic_levels(PARENTS)

    def fn(rotvecs, joints_rest):
        posed, srot, stransl = forward_kinematics(axis_angle_to_rotmat(rotvecs), joints_rest, levels)
        return posed, skin_points(pts, w, srot, stransl)

    rotvecs = torch.tensor(rng.normal(0, 0.7, (1, nj, 3)), requires_grad=True)
    assert torch.autograd.gradcheck(fn, (rotvecs, joints))


@pytest.mark.parametrize("scale", [0.0, 1e-8])
def test_rotation_gradient_finite_near_zero(scale):
    x = torch.full((2, 3), scale, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(axis_angle_to_rotmat, (x,))
