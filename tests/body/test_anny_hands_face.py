"""anny-hands-face: the cmu_mb body kept, fingers bending at their own joints, face units,
face tables, fast path against the mesh path, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from smplify.body import load_body_model
from smplify.body.anny_face_table import FACE68_CHAINS, load_table
from smplify.body.registry import hands_face_spec
from smplify.errors import ShapeError
from smplify.keypoints.layouts import get_layout

COARSE = ("LThumb", "LeftFingerBase", "LeftHandFinger1", "RThumb", "RightFingerBase", "RightHandFinger1")


@pytest.fixture(scope="module")
def model():
    return load_body_model("anny-hands-face")


@pytest.fixture(scope="module")
def body():
    return load_body_model("anny")


def _params(model, B=2, seed=0, scale=0.3):
    g = torch.Generator().manual_seed(seed)
    return {"pose": scale * torch.randn(B, model.num_pose_joints, 3, generator=g),
            "shape": torch.rand(B, model.num_shape, generator=g) * 0.6 + 0.2,
            "global_orient": torch.randn(B, 3, generator=g), "transl": torch.randn(B, 3, generator=g)}


def test_rig_extends_cmu_mb(model, body):
    assert model.num_joints == 60 and model.joint_names[:31] == body.joint_names
    assert tuple(model.parents[:31]) == tuple(body.parents)
    assert all(0 <= p < j for j, p in enumerate(model.parents) if j > 0)
    assert len(model.face_unit_names) == 52 and "jawOpen" in model.face_unit_names
    for side in ("left", "right"):
        assert len(model.hand_joint_names[side]) == 16
    assert hands_face_spec("anny") == "anny-hands-face" and hands_face_spec("smplx:/x.npz") == "smplx:/x.npz"


def test_body_at_rest_hands_is_cmu_mb(model, body):
    """With the fingers, jaw and eyes at rest and the coarse hand bones unposed, mesh and body
    keypoints are AnnyBody's (the skinning only shares out the hand and head weights)."""
    p = _params(body)
    for n in COARSE:
        p["pose"][:, body.joint_index(n) - 1] = 0.0
    a = body(**p, layout="h36m17", vertices=True)
    b = model(**p, layout="h36m17", vertices=True)   # a (B, 30, 3) pose: the rest at zero
    assert torch.allclose(a.vertices, b.vertices, atol=1e-5)
    assert torch.allclose(a.keypoints, b.keypoints, atol=1e-5)
    c = model(**p, layout="coco17")
    assert torch.allclose(body(**p, layout="coco17").keypoints, c.keypoints, atol=1e-5)


def test_fingers_bend_at_their_own_joints(model):
    p = model.zero_params(1)
    del p["face_units"]
    rest = model(**p, layout="hand21_left").keypoints[0]
    names = get_layout("hand21_left").joints
    j = model.joint_index("finger3-2.L")          # middle finger PIP
    p["pose"][0, j - 1] = model.rest_bone_frames(p["shape"])[0, j] @ torch.tensor([1.0, 0.0, 0.0])
    bent = model(**p, layout="hand21_left").keypoints[0]
    moved = (bent - rest).norm(dim=-1) > 1e-4
    assert {names[k] for k in np.nonzero(moved.numpy())[0]} == {"left_middle3", "left_middle4"}


def test_face_units_move_the_face_only(model):
    p = model.zero_params(1)
    fu = torch.zeros(1, 52)
    fu[0, model.face_unit_names.index("jawOpen")] = 1.0
    a = model(**p, layout="wholebody133").keypoints[0]       # zero_params: neutral face units
    b = model(**{**p, "face_units": fu}, layout="wholebody133").keypoints[0]
    d = (b - a).norm(dim=-1)
    names = get_layout("wholebody133").joints
    assert d[names.index("face8")] > 0.01          # the chin drops by over a centimetre
    assert d[1:23].max() < 1e-5 and d[91:].max() < 1e-6   # body and hands do not move,
    assert d[0] < 0.002                                     # anny's jawOpen pulls the nose 1 mm
    with pytest.raises(ShapeError):
        model(**{**p, "face_units": torch.zeros(1, 51)}, layout="coco17")


@pytest.mark.parametrize("layout", ["wholebody133", "mediapipe_face468", "body25_hands_face"])
def test_fast_path_matches_mesh(model, layout):
    p = _params(model)
    fu = 0.6 * torch.rand(2, 52, generator=torch.Generator().manual_seed(3))
    out = model(**p, layout=layout, vertices=True, face_units=fu)
    ref = model.regress_from_mesh(out.vertices, out.joints, layout)
    spec = model._specs[layout]
    heads = [k for k, e in enumerate(spec) if e and not any(t.startswith("tail:") for t, _ in e)]
    assert out.keypoint_valid.all()
    assert torch.allclose(out.keypoints[:, heads], ref[:, heads], atol=2e-5)


def test_gradients_reach_fingers_and_face(model):
    p = {k: v.double() for k, v in _params(model, B=1).items()}
    m = model.double()
    try:
        fu = torch.full((1, 52), 0.2, dtype=torch.float64, requires_grad=True)
        pose = p["pose"].requires_grad_(True)

        def f(pose, fu):
            return m(pose, p["shape"], p["global_orient"], p["transl"], layout="wholebody133",
                     face_units=fu).keypoints[:, 23:].sum()

        assert torch.autograd.gradcheck(f, (pose, fu), eps=1e-6, atol=1e-5)
    finally:
        model.float()


def test_face_table(model):
    t = load_table()
    assert t["mp468_vertices"].shape == (468, 3) and np.allclose(t["mp468_weights"].sum(1), 1)
    assert np.allclose(t["face68_weights"].sum(1), 1)
    assert (t["consistency_px"] < 4).all()           # mediapipe's points agree across the views
    X = model.template.double().numpy()
    P = (X[t["face68_vertices"]] * t["face68_weights"][..., None]).sum(1)
    # the person's right is -x: jaw 0, brow 17, eye corner 36, mouth corner 48 on the right
    for r, l in ((0, 16), (17, 26), (36, 45), (48, 54), (31, 35)):
        assert P[r, 0] < -0.01 < 0.01 < P[l, 0]
        assert abs(P[r, 0] + P[l, 0]) < 0.01 and abs(P[r, 1] - P[l, 1]) < 0.01   # symmetric
    assert P[8, 1] < P[57, 1] < P[33, 1] < P[30, 1] < P[27, 1] < P[19, 1]      # chin .. brow
    assert sum(len(f) for _, _, f in FACE68_CHAINS) == 68


def test_split_pose(model):
    pose = torch.randn(4, 59, 3)
    parts = model.split_pose(pose)
    assert parts["body"].shape == (4, 30, 3) and parts["left_hand"].shape == (4, 16, 3)
    assert torch.equal(parts["jaw"], pose[:, model.joint_index("jaw") - 1])
