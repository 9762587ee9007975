"""SMPL+D: rest-pose offsets in the body models' forward move the mesh only, and re-pose with it."""

import sys
from pathlib import Path

import numpy as np
import pytest
import roma
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "body"))


@pytest.fixture(scope="module")
def anny():
    from smplify.body import load_body_model

    return load_body_model("anny")


def test_anny_rest_offsets(anny):
    p = anny.zero_params(2)
    p["pose"][1, 5] = torch.tensor([0.3, 0.2, -0.1])
    p["global_orient"][1] = torch.tensor([0.0, 1.0, 0.0])
    base = anny(**p, vertices=True, layout="coco17")
    zero = anny(**p, vertices=True, layout="coco17", rest_offsets=torch.zeros(1, anny.num_vertices, 3))
    assert torch.equal(base.vertices, zero.vertices)
    d = torch.zeros(1, anny.num_vertices, 3)
    d[..., 2] = 0.01                                   # 1 cm forward in the rest pose
    out = anny(**p, vertices=True, layout="coco17", rest_offsets=d)
    assert torch.equal(out.keypoints, base.keypoints) and torch.equal(out.joints, base.joints)
    assert torch.allclose(out.vertices[0] - base.vertices[0], torch.tensor([0.0, 0.0, 0.01]), atol=1e-5)
    # turned 1 rad about +y, the offsets turn with the body (far from the posed joint's bones)
    R = roma.rotvec_to_rotmat(torch.tensor([0.0, 1.0, 0.0]))
    moved = out.vertices[1] - base.vertices[1]
    feet = anny.vertex_part == anny.part_names.index("left_foot")
    assert torch.allclose(moved[feet], R @ torch.tensor([0.0, 0.0, 0.01]), atol=1e-4)


def test_smpl_rest_offsets(tmp_path):
    from smpl_synth import make_model, write_npz  # tests/body helper

    from smplify.body.smpl_model import load_smpl_family

    write_npz(tmp_path / "m.npz", make_model("smpl"))
    body = load_smpl_family(tmp_path / "m.npz", "smpl")
    p = body.zero_params(1)
    d = torch.zeros(1, body.num_vertices, 3)
    d[..., 1] = 0.02
    base = body(**p, vertices=True)
    out = body(**p, vertices=True, rest_offsets=d)
    assert torch.allclose(out.vertices - base.vertices, d, atol=1e-6)
    assert torch.equal(out.joints, base.joints)
    p["pose"][0, 3] = 0.4
    moved = body(**p, vertices=True, rest_offsets=d).vertices - body(**p, vertices=True).vertices
    assert torch.isfinite(moved).all() and float(moved.norm(dim=-1).max()) <= 0.02 + 1e-5
