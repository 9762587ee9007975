"""The discrete joint search's variants: one joint turned about one of its own axes, the rest unchanged."""

import math

import roma
import torch

from smplify.register.perturb import joint_variants


def test_each_variant_turns_one_joint_about_its_own_axis():
    g = torch.Generator().manual_seed(0)
    pose = 0.5 * torch.randn(20, 3, generator=g, dtype=torch.float64)
    joints = [3, 11]
    var = joint_variants(pose, joints, 30.0)
    assert var.shape == (12, 20, 3)
    R = roma.rotvec_to_rotmat(pose)
    for n, j in enumerate(joints):
        for a in range(6):
            v = var[n * 6 + a]
            others = [k for k in range(20) if k != j]
            assert torch.equal(v[others], pose[others])
            # R_j^T R_j' is the turn: 30 degrees about axis a // 2, sign by a % 2
            turn = roma.rotmat_to_rotvec(R[j].T @ roma.rotvec_to_rotmat(v[j]))
            want = torch.zeros(3, dtype=torch.float64)
            want[a // 2] = math.radians(30.0) * (1 if a % 2 == 0 else -1)
            assert torch.allclose(turn, want, atol=1e-9)
