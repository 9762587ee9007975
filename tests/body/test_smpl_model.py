"""SmplFamilyBody on generated model files, checked against an independent NumPy reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from smpl_synth import make_model, write_npz

from smplify.body.base import BodyModel
from smplify.body.smpl_model import SHAPE_LIMIT, load_smpl_family
from smplify.errors import LayoutError, ShapeError
from smplify.keypoints.layouts import get_layout


def _reference(a, pose, betas, go, transl):
    """SMPL forward written out per joint with 4x4 matrices (Loper et al. 2015, eqs. 1-4)."""
    parents = a["kintree_table"][0].astype(np.int64)
    parents[0] = -1
    nb = betas.shape[0]
    v_shaped = a["v_template"] + a["shapedirs"][:, :, :nb] @ betas
    joints = a["J_regressor"] @ v_shaped
    rots = [Rotation.from_rotvec(r).as_matrix() for r in np.concatenate([go[None], pose])]
    feat = np.concatenate([(r - np.eye(3)).ravel() for r in rots[1:]])
    v_posed = v_shaped + a["posedirs"] @ feat
    world, skin = [], []
    for j, p in enumerate(parents):
        local = np.eye(4)
        local[:3, :3] = rots[j]
        local[:3, 3] = joints[j] - (joints[p] if p >= 0 else 0)
        world.append(local if p < 0 else world[p] @ local)
        unrest = np.eye(4)
        unrest[:3, 3] = -joints[j]
        skin.append(world[j] @ unrest)
    vh = np.concatenate([v_posed, np.ones((len(v_posed), 1))], axis=1)
    verts = np.zeros_like(v_posed)
    for j in range(len(parents)):
        verts += a["weights"][:, j:j + 1] * (vh @ skin[j].T)[:, :3]
    offset = (a["J_regressor"] @ a["v_template"])[0]
    posed_joints = np.stack([w[:3, 3] for w in world])
    return verts - offset + transl, posed_joints - offset + transl


def _params(m, rng, b=2, scale=0.5, dtype=torch.float32):
    return {"pose": torch.tensor(rng.normal(0, scale, (b, m.num_pose_joints, 3)), dtype=dtype),
            "shape": torch.tensor(rng.normal(0, 1, (b, m.num_shape)), dtype=dtype),
            "global_orient": torch.tensor(rng.normal(0, 1, (b, 3)), dtype=dtype),
            "transl": torch.tensor(rng.normal(0, 1, (b, 3)), dtype=dtype)}


@pytest.fixture(scope="module")
def smpl_small(tmp_path_factory):
    a = make_model("smpl", 300, num_betas=10, seed=1)
    path = tmp_path_factory.mktemp("smpl") / "SMPL_NEUTRAL.npz"
    write_npz(path, a)
    return a, load_smpl_family(path, "smpl")


@pytest.fixture(scope="module")
def smplh_full(tmp_path_factory):
    """Official SMPL+H vertex count, so the official landmark vertices apply (AMASS-style .npz)."""
    a = make_model("smplh", 6890, num_betas=16, seed=2)
    path = tmp_path_factory.mktemp("smplh") / "SMPLH_male.npz"
    write_npz(path, a)
    return a, load_smpl_family(path, "smplh")


def test_interface(smpl_small):
    _, m = smpl_small
    assert isinstance(m, BodyModel) and m.name == "smpl"
    assert m.num_joints == 24 and m.num_pose_joints == 23 and m.num_shape == 10
    assert m.joint_names[:3] == ("pelvis", "left_hip", "right_hip") and m.joint_names[-1] == "right_hand"
    assert m.parents[0] == -1 and all(m.parents[j] < j for j in range(1, 24))
    assert m.faces.dtype == torch.int64 and m.faces.shape[1] == 3
    assert m.v_template.dtype == torch.float32
    assert torch.all(m.shape_low == -SHAPE_LIMIT) and torch.all(m.shape_high == SHAPE_LIMIT)
    assert torch.all(m.shape_default == 0)
    assert {"coco17", "coco17_feet", "body25", "h36m17"} <= set(m.layouts)
    assert "body25_hands" not in m.layouts  # SMPL has no finger joints


def test_rest_pose_is_template(smpl_small):
    a, m = smpl_small
    out = m(**m.zero_params(2), vertices=True)
    offset = (a["J_regressor"] @ a["v_template"])[0]
    np.testing.assert_allclose(out.vertices[1].numpy(), a["v_template"] - offset, atol=1e-6)
    np.testing.assert_allclose(out.joints[0].numpy(), a["J_regressor"] @ a["v_template"] - offset, atol=1e-6)
    assert out.joints[0, 0].abs().max() < 1e-6  # the rest pelvis is the origin of the model frame
    assert out.joints.dtype == torch.float32 and out.keypoints is None


def test_matches_independent_reference(smpl_small):
    a, m = smpl_small
    rng = np.random.default_rng(5)
    p = _params(m, rng)
    out = m(**p, vertices=True)
    for i in range(2):
        verts, joints = _reference(a, *(p[k][i].double().numpy() for k in ("pose", "shape", "global_orient", "transl")))
        np.testing.assert_allclose(out.vertices[i].numpy(), verts, atol=2e-5)
        np.testing.assert_allclose(out.joints[i].numpy(), joints, atol=2e-5)


def test_single_joint_rotation_moves_only_its_subtree(tmp_path):
    a = make_model("smpl", 400, seed=3, posedir_scale=0.0)  # no pose correctives: pure skinning
    write_npz(tmp_path / "m.npz", a)
    m = load_smpl_family(tmp_path / "m.npz", "smpl")
    elbow = m.joint_index("left_elbow")
    subtree = [j for j in range(m.num_joints) if j == elbow or _ancestor(m.parents, elbow, j)]
    assert [m.joint_names[j] for j in subtree] == ["left_elbow", "left_wrist", "left_hand"]
    p = m.zero_params(1)
    p["pose"][0, elbow - 1] = torch.tensor([0.0, -np.pi / 2, 0.0])  # bend 90 deg about +y
    out, rest = m(**p, vertices=True), m(**m.zero_params(1), vertices=True)
    moved = (out.vertices[0] - rest.vertices[0]).norm(dim=1) > 1e-6
    w_sub = a["weights"][:, subtree].sum(1)
    assert moved.numpy()[w_sub > 0].all() and not moved.numpy()[w_sub == 0].any()
    rot = torch.tensor(Rotation.from_rotvec([0, -np.pi / 2, 0]).as_matrix(), dtype=torch.float32)
    centre = rest.joints[0, elbow]
    rigid = w_sub > 1 - 1e-9
    expected = (rest.vertices[0, rigid] - centre) @ rot.T + centre
    torch.testing.assert_close(out.vertices[0, rigid], expected, atol=1e-6, rtol=0)
    # the forearm, pointing to +x (the body's left) in the T-pose, now points forward (+z)
    fore = out.joints[0, elbow + 2] - out.joints[0, elbow]
    assert fore[2] > 0.2 and abs(fore[0]) < 1e-5
    keep = [j for j in range(m.num_joints) if j not in subtree[1:]]
    torch.testing.assert_close(out.joints[0, keep], rest.joints[0, keep])


def _ancestor(parents, a, j):
    while j > 0:
        j = parents[j]
        if j == a:
            return True
    return False


def test_betas_move_vertices_by_shapedirs(smpl_small):
    a, m = smpl_small
    p = m.zero_params(1)
    p["shape"][0, 3] = 1.5
    out = m(**p, vertices=True)
    offset = (a["J_regressor"] @ a["v_template"])[0]
    expected = a["v_template"] + 1.5 * a["shapedirs"][:, :, 3] - offset
    np.testing.assert_allclose(out.vertices[0].numpy(), expected, atol=1e-6)


def test_global_orient_rotates_about_rest_root_and_transl_adds(smpl_small):
    _, m = smpl_small
    rng = np.random.default_rng(6)
    p = _params(m, rng, b=1)
    base = m(**{**p, "global_orient": torch.zeros(1, 3), "transl": torch.zeros(1, 3)}, vertices=True)
    out = m(**{**p, "transl": torch.zeros(1, 3)}, vertices=True)
    root = base.joints[0, 0]
    torch.testing.assert_close(out.joints[0, 0], root)  # the root does not move
    rot = torch.tensor(Rotation.from_rotvec(p["global_orient"][0].numpy()).as_matrix(), dtype=torch.float32)
    torch.testing.assert_close(out.vertices[0], (base.vertices[0] - root) @ rot.T + root, atol=1e-5, rtol=0)
    moved = m(**p, vertices=True)
    torch.testing.assert_close(moved.vertices, out.vertices + p["transl"][:, None], atol=1e-6, rtol=0)


def test_model_frame_left_right_and_facing(smplh_full):
    """y up, facing +z, +x the body's left; COCO left_wrist is the model's left wrist."""
    _, m = smplh_full
    out = m(**m.zero_params(1), layout="coco17")
    kp = dict(zip(get_layout("coco17").joints, out.keypoints[0]))
    torch.testing.assert_close(kp["left_wrist"], out.joints[0, m.joint_index("left_wrist")])
    assert kp["left_wrist"][0] > 0.5 and kp["right_wrist"][0] < -0.5
    assert kp["nose"][2] > kp["left_ear"][2] and kp["nose"][1] > kp["left_shoulder"][1]
    assert kp["left_eye"][0] > 0 > kp["right_eye"][0]
    turned = m(**{**m.zero_params(1), "global_orient": torch.tensor([[0.0, np.pi, 0.0]])}, layout="coco17")
    assert turned.keypoints[0, 9, 0] < -0.5  # facing the camera (-z), the left wrist is on -x


@pytest.mark.parametrize("layout", ["coco17_feet", "body25", "body25_hands", "h36m17", "wholebody133"])
def test_keypoint_fast_path_equals_full_mesh(smplh_full, layout):
    _, m = smplh_full
    p = _params(m, np.random.default_rng(7), b=2, scale=0.3)
    fast = m(**p, layout=layout)
    full = m(**p, layout=layout, vertices=True)
    assert fast.vertices is None and fast.layout == layout
    torch.testing.assert_close(fast.keypoints, full.keypoints)
    names = get_layout(layout).joints
    valid = fast.keypoint_valid
    assert valid.dtype == torch.bool and valid.shape == (len(names),)
    for k, name in enumerate(names):
        kp = fast.keypoints[:, k]
        if name in m.keypoint_vertices and name not in ("left_hand_root", "right_hand_root"):
            torch.testing.assert_close(kp, full.vertices[:, m.keypoint_vertices[name]])
        elif name == "neck":
            torch.testing.assert_close(kp, full.joints[:, [16, 17]].mean(1))
        elif not valid[k]:
            assert kp.abs().max() == 0
    assert not valid[[names.index(n) for n in names if n.startswith("face")]].any() if layout == "wholebody133" else True


def test_official_landmarks_and_hands(smplh_full):
    _, m = smplh_full
    assert m.keypoint_vertices["nose"] == 332 and m.keypoint_vertices["left_big_toe"] == 3216
    out = m(**m.zero_params(1), layout="body25_hands")
    names = get_layout("body25_hands").joints
    assert out.keypoint_valid.all()  # SMPL+H regresses every BODY-25 + hand point
    tip, dip = out.keypoints[0, names.index("left_index4")], out.keypoints[0, names.index("left_index3")]
    assert tip[0] > dip[0]  # the fingertip lies beyond the last index joint (+x on the left hand)
    assert m.vertex_part[332] == m.part_names.index("head")
    assert m.vertex_part[3216] == m.part_names.index("left_foot")


def test_misplaced_landmarks_are_invalid_with_a_warning(tmp_path):
    a = make_model("smpl", 6890, seed=5)
    a["weights"][332] = np.eye(24)[10]  # the "nose" vertex now skins with the left foot
    write_npz(tmp_path / "odd.npz", a)
    with pytest.warns(UserWarning, match=r"odd.npz: landmark .* nose \(vertex 332: left_foot"):
        m = load_smpl_family(tmp_path / "odd.npz", "smpl")
    valid = dict(zip(get_layout("coco17").joints, m.keypoint_valid("coco17").tolist()))
    assert not valid["nose"] and valid["left_eye"]


def test_other_topology_marks_landmarks_invalid(tmp_path):
    a = make_model("smplx", 700, num_betas=20, seed=4)
    write_npz(tmp_path / "SMPLX_NEUTRAL.npz", a)
    m = load_smpl_family(tmp_path / "SMPLX_NEUTRAL.npz", "smplx")
    assert m.num_joints == 55 and m.num_shape == 10  # 10 identity + 10 expression in the file
    names = get_layout("body25_hands").joints
    valid = dict(zip(names, m.keypoint_valid("body25_hands").tolist()))
    assert not valid["nose"] and not valid["left_big_toe"] and not valid["left_index4"]
    assert valid["left_wrist"] and valid["left_index3"] and valid["neck"] and valid["right_hand_root"]
    h36m = dict(zip(get_layout("h36m17").joints, m.keypoint_valid("h36m17").tolist()))
    assert all(h36m.values())  # head_top is the highest rest vertex of the head
    out = m(**m.zero_params(1), layout="coco17")
    assert out.keypoints[0, 0].abs().max() == 0  # invalid points are zeros


def test_parts_follow_dominant_joint(smpl_small):
    a, m = smpl_small
    dom = a["weights"].argmax(1)
    names = m.part_names
    assert m.vertex_part.shape == (m.num_vertices,)
    elbow_part = m.vertex_part[torch.as_tensor(dom == m.joint_index("left_elbow"))]
    assert elbow_part.numel() and torch.all(elbow_part == names.index("left_forearm"))
    thigh = m.vertex_part[torch.as_tensor(dom == m.joint_index("right_hip"))]
    assert torch.all(thigh == names.index("right_thigh"))
    assert set(m.vertex_part.tolist()) == set(range(len(names)))


def test_bad_layout_and_shapes(smpl_small):
    _, m = smpl_small
    p = m.zero_params(1)
    with pytest.raises(LayoutError, match="body25_hands"):
        m(**p, layout="body25_hands")
    with pytest.raises(ShapeError, match="pose"):
        m(**{**p, "pose": torch.zeros(1, 21, 3)})
    with pytest.raises(ShapeError, match="shape"):
        m(**{**p, "shape": torch.zeros(1, 3)})


def test_gradcheck_float64(tmp_path):
    a = make_model("smpl", 200, num_betas=3, seed=8)
    write_npz(tmp_path / "tiny.npz", a)
    dom = a["weights"].argmax(1)
    marks = {"nose": int(np.argmax(dom == 15)), "left_big_toe": int(np.argmax(dom == 10)),
             "right_heel": int(np.argmax(dom == 8))}  # vertices of the head, left foot, right ankle
    m = load_smpl_family(tmp_path / "tiny.npz", "smpl", num_betas=3, keypoint_vertices=marks).double()
    assert m.keypoint_vertices.keys() >= marks.keys()
    rng = np.random.default_rng(9)
    p = {k: v.requires_grad_() for k, v in _params(m, rng, b=1, scale=0.4, dtype=torch.float64).items()}

    def fn(pose, shape, go, transl):
        out = m(pose, shape, go, transl, layout="coco17_feet", vertices=True)
        return out.joints, out.keypoints, out.vertices[:, ::10]

    assert torch.autograd.gradcheck(fn, tuple(p.values()))


def test_gradients_finite_at_rest(smplh_full):
    _, m = smplh_full
    p = {k: v.requires_grad_() for k, v in m.zero_params(2).items()}
    out = m(**p, layout="body25_hands")
    out.keypoints.square().sum().backward()
    for v in p.values():
        assert torch.isfinite(v.grad).all()
    assert p["shape"].grad.abs().sum() > 0 and p["transl"].grad.abs().sum() > 0
