"""AnnyBody: shapes, conventions (frame, left/right, global_orient/transl), fast path, gradients."""

from __future__ import annotations

import copy

import pytest
import torch
from kornia.geometry.conversions import axis_angle_to_rotation_matrix

from smplify.body import BodyOutput, load_body_model
from smplify.errors import LayoutError, ShapeError
from smplify.keypoints.layouts import get_layout


@pytest.fixture(scope="module")
def model():
    return load_body_model("anny")


def _params(model, B=3, seed=0, scale=0.4):
    g = torch.Generator().manual_seed(seed)
    return {
        "pose": scale * torch.randn(B, model.num_pose_joints, 3, generator=g),
        "shape": torch.rand(B, model.num_shape, generator=g) * 0.9 + 0.05,
        "global_orient": torch.randn(B, 3, generator=g),
        "transl": torch.randn(B, 3, generator=g),
    }


def test_attributes(model):
    assert model.name == "anny" and model.num_joints == 31 and model.num_pose_joints == 30
    assert model.joint_names[0] == "Hips" and model.parents[0] == -1
    assert all(0 <= p < j for j, p in enumerate(model.parents) if j > 0)
    assert model.shape_names[:6] == ("gender", "age", "muscle", "weight", "height", "proportions")
    assert model.num_shape == 15 and model.shape_names[6] == "torso_length"
    assert torch.equal(model.shape_low[6:], -torch.ones(9)) and torch.equal(model.shape_default[6:], torch.zeros(9))
    assert torch.all(model.shape_low <= model.shape_default) and torch.all(model.shape_default <= model.shape_high)
    assert model.faces.dtype == torch.int64 and model.faces.shape[1] == 3
    assert int(model.faces.max()) < model.num_vertices == 13718
    assert model.vertex_part.shape == (13718,) and int(model.vertex_part.max()) < len(model.part_names)
    assert set(model.part_names) >= {"head", "left_hand", "right_foot", "chest", "pelvis"}
    assert {"coco17", "coco17_feet", "body25", "blazepose33", "h36m17", "body25_hands"} <= set(model.layouts)


def test_load_is_cached(model):
    assert load_body_model("anny") is model


@pytest.mark.parametrize("layout", ["coco17", "coco17_feet", "body25", "blazepose33", "h36m17",
                                    "body25_hands", "wholebody133"])
def test_output_shapes(model, layout):
    p = _params(model, B=2)
    out = model(**p, layout=layout)
    K = len(get_layout(layout))
    assert isinstance(out, BodyOutput) and out.vertices is None and out.layout == layout
    assert out.joints.shape == (2, 31, 3) and out.joints.dtype == torch.float32
    assert out.keypoints.shape == (2, K, 3) and out.keypoints.dtype == torch.float32
    assert out.keypoint_valid.shape == (K,) and out.keypoint_valid.dtype == torch.bool
    assert torch.all(out.keypoints[:, ~out.keypoint_valid] == 0)
    assert torch.equal(model.keypoint_valid(layout), out.keypoint_valid)
    if layout != "wholebody133":
        assert bool(out.keypoint_valid.all())
    else:  # the 68 face points are not regressed
        assert int(out.keypoint_valid.sum()) == 133 - 68


def test_vertices_and_alias(model):
    out = model(**_params(model, B=2), layout="coco", vertices=True)
    assert out.vertices.shape == (2, 13718, 3) and out.vertices.dtype == torch.float32
    assert out.layout == "coco17"


@pytest.mark.parametrize("layout", ["coco17_feet", "body25", "h36m17", "blazepose33", "body25_hands"])
def test_fast_path_matches_full_mesh(model, layout):
    p = _params(model, B=3, seed=1, scale=0.6)
    out = model(**p, layout=layout, vertices=True)
    ref = model.regress_from_mesh(out.vertices, out.joints, layout)
    err = (out.keypoints - ref).norm(dim=-1)[:, out.keypoint_valid]
    assert float(err.max()) < 1e-4  # 0.1 mm: float32 sums over the mesh (one ear point reaches 0.04 mm)


def test_h36m17_proportions_follow_h36m(model):
    """h36m17 uses H36M's skeleton, not the anatomical hip centres: pelvis-hip ~0.13 m, thigh about
    the shank, pelvis-thorax 1.05-1.3 shanks (the UpLeg heads gave 0.10 m, 0.98 and 1.30, which
    bent fits of H36M 2D into a crouch); the pelvis is the hips' midpoint and the hips are fixed
    in the pelvis; mpii16 keeps the UpLeg heads."""
    for seed in (None, 3):
        p = model.zero_params(1)
        if seed is not None:  # the legs posed (pose rows are joint_names[1:]), same shape
            p["pose"] = p["pose"].clone()
            for b in ("LeftUpLeg", "LeftLeg", "RightUpLeg"):
                p["pose"][0, model.joint_names.index(b) - 1] = torch.tensor([0.9, 0.3, -0.4])
        k = dict(zip(get_layout("h36m17").joints, model(**p, layout="h36m17").keypoints[0]))
        L = lambda a, b: float((k[a] - k[b]).norm())  # noqa: E731
        torch.testing.assert_close(k["pelvis"], 0.5 * (k["left_hip"] + k["right_hip"]))
        if seed is None:
            ph0, thigh0 = L("pelvis", "left_hip"), L("left_hip", "left_knee")
            shank = L("left_knee", "left_ankle")
            assert 0.12 < L("pelvis", "left_hip") < 0.14
            assert 1.0 < thigh0 / shank < 1.06
            assert 1.15 < L("pelvis", "thorax") / shank < 1.3
            assert 0.35 < L("pelvis", "spine") / L("pelvis", "thorax") < 0.6
        else:
            # joint centres fixed in the pelvis; the thigh keeps its length up to the ~2 cm
            # between H36M's hip and anny's rotation centre
            assert abs(L("pelvis", "left_hip") - ph0) < 1e-4
            assert abs(L("left_hip", "left_knee") - thigh0) < 5e-3
    m = dict(zip(get_layout("mpii16").joints, model(**model.zero_params(1), layout="mpii16").keypoints[0]))
    torch.testing.assert_close(m["left_hip"], model(**model.zero_params(1)).joints[0, model.joint_names.index("LeftUpLeg")])


def test_rest_pose_frame(model):
    out = model(**model.zero_params(1), layout="coco17_feet", vertices=True)
    k = dict(zip(get_layout("coco17_feet").joints, out.keypoints[0]))
    # up is +y: head above hips above ankles; standing about 1.6-1.8 m tall
    assert k["nose"][1] > k["left_hip"][1] > k["left_knee"][1] > k["left_ankle"][1]
    height = out.vertices[0, :, 1].max() - out.vertices[0, :, 1].min()
    assert 1.5 < float(height) < 1.9
    # facing +z: the nose is in front of the ears, the toes in front of the heels
    assert k["nose"][2] > k["left_ear"][2] + 0.05 and k["nose"][2] > k["right_ear"][2] + 0.05
    assert k["left_big_toe"][2] > k["left_heel"][2] + 0.1
    # the root sits near the origin (a few cm)
    assert float(out.joints[0, 0].norm()) < 0.1


def test_left_is_left(model):
    """The body's own left is +x in the model frame, and COCO's left_* points are on it."""
    p = model.zero_params(1)
    for layout in ("coco17_feet", "body25", "blazepose33", "h36m17", "body25_hands"):
        out = model(**p, layout=layout)
        for name, x in zip(get_layout(layout).joints, out.keypoints[0, :, 0]):
            if name.startswith("left_"):
                assert float(x) > 0.01, (layout, name)
            elif name.startswith("right_"):
                assert float(x) < -0.01, (layout, name)
    joints = model(**p).joints[0]
    tails = model.rest_bone_tails(p["shape"])[0]  # LHipJoint / RHipJoint start at the pelvis centre
    for j, name in enumerate(model.joint_names):
        if name.startswith(("Left", "L")) and name != "LowerBack":
            assert float(tails[j, 0]) > 0.01, name
        elif name.startswith(("Right", "R")):
            assert float(tails[j, 0]) < -0.01, name
    verts = model(**p, vertices=True).vertices[0]
    for part in ("left_hand", "left_foot", "left_upper_arm"):
        assert float(verts[model.vertex_part == model.part_names.index(part), 0].mean()) > 0.05
    # the left wrist is the end of the left forearm bone
    out = model(**p, layout="coco17")
    lw = out.keypoints[0, get_layout("coco17").index("left_wrist")]
    assert float((lw - joints[model.joint_index("LeftHand")]).norm()) < 0.04


def test_global_orient_and_transl(model):
    """Output = R(global_orient) (X - root_rest) + root_rest + transl (base.py)."""

    p = _params(model, B=2, seed=3)
    go, tr = p["global_orient"], p["transl"]
    out = model(**p, layout="body25", vertices=True)
    p0 = dict(p, global_orient=torch.zeros_like(go), transl=torch.zeros_like(tr))
    out0 = model(**p0, layout="body25", vertices=True)
    R = axis_angle_to_rotation_matrix(go)
    root = model.rest_joints(p["shape"])[:, 0]
    for a, b in ((out.joints, out0.joints), (out.keypoints, out0.keypoints), (out.vertices, out0.vertices)):
        want = (b - root[:, None]) @ R.transpose(1, 2) + root[:, None] + tr[:, None]
        assert torch.allclose(a, want, atol=1e-5)
    assert torch.allclose(out0.joints[:, 0], root, atol=1e-6)


def test_single_joint_rotation_in_parent_axes(model):
    """At rest, a pose vector on a joint rotates its subtree about that joint, around the model axis."""

    p = model.zero_params(1)
    j = model.joint_index("LeftForeArm")
    p["pose"][0, j - 1] = torch.tensor([0.0, 0.0, 0.7])  # about the model's z (front) axis
    out = model(**p)
    rest = model(**model.zero_params(1)).joints
    R = axis_angle_to_rotation_matrix(torch.tensor([[0.0, 0.0, 0.7]]))[0]
    hand = model.joint_index("LeftHand")
    want = R @ (rest[0, hand] - rest[0, j]) + rest[0, j]
    assert torch.allclose(out.joints[0, hand], want, atol=1e-5)
    moved = (out.joints - rest).norm(dim=-1)[0] > 1e-6
    sub = {i for i in range(31) if _is_descendant(model.parents, i, j) and i != j}
    assert {int(i) for i in moved.nonzero()} == sub


def _is_descendant(parents, i, j):
    while i >= 0:
        if i == j:
            return True
        i = int(parents[i])
    return False


def test_shape_changes_height_and_batch_broadcast(model):
    p = model.zero_params(2)
    p["shape"][1, model.shape_names.index("height")] = 1.0
    v = model(**p, vertices=True).vertices
    h = v[..., 1].max(1).values - v[..., 1].min(1).values
    assert float(h[1]) > float(h[0]) + 0.05
    p1 = dict(p, shape=p["shape"][:1])
    out = model(**p1, layout="coco17")
    assert out.keypoints.shape == (2, 17, 3)


def test_rest_helpers(model):
    shape = torch.rand(2, 15)
    frames = model.rest_bone_frames(shape)
    assert frames.shape == (2, 31, 3, 3)
    eye = torch.eye(3).expand_as(frames)
    assert torch.allclose(frames.transpose(-1, -2) @ frames, eye, atol=1e-5)
    assert torch.allclose(torch.linalg.det(frames), torch.ones(2, 31), atol=1e-5)
    heads, tails = model.rest_joints(shape), model.rest_bone_tails(shape)
    d = torch.nn.functional.normalize(tails - heads, dim=-1)
    assert torch.allclose((frames[:, 1:, :, 1] * d[:, 1:]).sum(-1), torch.ones(2, 30), atol=1e-5)
    assert torch.allclose(heads, model(torch.zeros(2, 30, 3), shape, torch.zeros(2, 3), torch.zeros(2, 3)).joints,
                          atol=1e-6)


def test_bad_inputs(model):
    p = _params(model, B=2)
    with pytest.raises(ShapeError, match=r"pose has shape \(2, 31, 3\), expected \(B, 30, 3\)"):
        model(**dict(p, pose=torch.zeros(2, 31, 3)))
    with pytest.raises(ShapeError, match="shape"):
        model(**dict(p, shape=torch.zeros(2, 10)))
    with pytest.raises(ShapeError, match="transl"):
        model(**dict(p, transl=torch.zeros(3, 3)))
    with pytest.raises(ShapeError):
        model(**dict(p, shape=torch.zeros(3, 6)))
    with pytest.raises(LayoutError, match="unknown keypoint layout"):
        model(**p, layout="nope")
    with pytest.raises(LayoutError, match="cannot regress"):
        model(**p, layout="body25_hands_face")


def test_gradcheck_float64(model):
    m64 = copy.deepcopy(model).double()
    p = {k: v.double().requires_grad_(True) for k, v in _params(model, B=1, seed=5).items()}
    p["pose"] = p["pose"].detach()[:, :, :]  # keep a few joints variable below

    def f(pose_sub, shape, go, tr):
        pose = torch.cat([pose_sub, torch.zeros(1, 30 - pose_sub.shape[1], 3, dtype=pose_sub.dtype)], 1)
        out = m64(pose, shape, go, tr, layout="coco17")
        return out.keypoints, out.joints

    pose_sub = (0.4 * torch.randn(1, 12, 3, dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(f, (pose_sub, p["shape"], p["global_orient"], p["transl"]),
                                    eps=1e-6, atol=1e-6)

    def g(pose, shape):
        return m64(pose, shape, p["global_orient"].detach(), p["transl"].detach(), vertices=True).vertices

    pose = (0.3 * torch.randn(1, 30, 3, dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(g, (pose, p["shape"]), eps=1e-6, atol=1e-6, fast_mode=True)


def test_gradient_at_default_shape_is_not_zero(model):
    """0.5 is an anchor of most phenotypes: the gradient there must still flow (one-sided); the
    proportions at 0 (between their two targets) pass a gradient too."""
    p = model.zero_params(1)
    p["shape"].requires_grad_(True)
    out = model(**p, layout="coco17")
    w = torch.rand(out.keypoints.shape, generator=torch.Generator().manual_seed(0))
    (out.keypoints * w).sum().backward()  # random weights: widths move x only, lengths mostly y
    assert bool((p["shape"].grad.abs() > 0).all())


def test_matches_anny_forward(model):
    """Our own FK + LBS equals anny's forward (local-ref pose, converted into the model frame)."""
    anny = pytest.importorskip("anny")
    from smplify.body.anny_cache import LOCAL_CHANGES, anny_cache_dir

    if not any(anny_cache_dir().glob("*/build_compact_model_data_*.safetensors")):
        pytest.skip("anny's own model data is not built (run `smplify cache build`)")

    a = anny.Anny(rig="cmu_mb", topology="anny", skinning_method="lbs", local_changes=list(LOCAL_CHANGES.values()))
    C = torch.tensor([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=torch.float64)
    p = _params(model, B=2, seed=7, scale=0.5)
    p["shape"][:, 6:] = p["shape"][:, 6:] * 2 - 1  # proportions of both signs
    ph = p["shape"][:, :6].double()
    n = model.pheno_proj.shape[1]  # the compact phenotype coefficients come first in both
    no_local = torch.zeros(2, len(a.local_change_labels), dtype=torch.float64)
    c_anny = a._get_phenotype_blendshape_coefficients(ph, no_local, ph[:, :0])[:, :n]
    assert torch.allclose(model.shape_to_coeffs(p["shape"])[:, :n].double(), c_anny, atol=1e-5)
    edge = torch.tensor([[0.0, 0.0, 0.5, 1.0, 1.0, 0.5], [1.0, 1 / 3, 0.0, 0.5, 0.0, 1.0],
                         [0.5, 2 / 3, 1.0, 0.0, 0.5, 0.0], [-0.2, 1.3, 0.5, 0.5, 0.5, 0.5]])
    none = torch.zeros(4, 0, dtype=torch.float64)
    c_edge = a._get_phenotype_blendshape_coefficients(edge.double(), no_local[:1].expand(4, -1), none)[:, :n]
    edge15 = torch.cat([edge, torch.zeros(4, 9)], 1)
    assert torch.allclose(model.shape_to_coeffs(edge15)[:, :n].double(), c_edge, atol=1e-5)
    local_kw = {lab: p["shape"][:, 6 + i].double() for i, lab in enumerate(LOCAL_CHANGES.values())}
    R = axis_angle_to_rotation_matrix(torch.cat([p["global_orient"][:, None], p["pose"]], 1).double().view(-1, 3))
    R = R.view(2, 31, 3, 3)
    D = torch.eye(4, dtype=torch.float64).repeat(2, 31, 1, 1)
    D[..., :3, :3] = C.T @ R @ C
    oa = a(pose_parameters=D, phenotype_kwargs=ph, local_changes_kwargs=local_kw)
    root = oa["rest_bone_heads"][:, 0] @ C.T
    va = oa["vertices"] @ C.T + root[:, None] + p["transl"].double()[:, None]
    ours = model(**p, vertices=True)
    assert float((va - ours.vertices.double()).norm(dim=-1).max()) < 1e-5
    frames = (C @ oa["rest_bone_poses"][:, :, :3, :3]).float()
    assert torch.allclose(model.rest_bone_frames(p["shape"]), frames, atol=1e-4)


def test_hand_points(model):
    """The 21 hand points sit on the hand: wrist = LeftHand head, tips farther out than knuckles."""
    from smplify.keypoints.layouts import hand21

    p = model.zero_params(1)
    for side, bone in (("left", "LeftHand"), ("right", "RightHand")):
        out = model(**p, layout=f"hand21_{side}")
        assert bool(out.keypoint_valid.all())
        k = dict(zip(hand21(side), out.keypoints[0]))
        wrist = model(**p).joints[0, model.joint_index(bone)]
        assert torch.allclose(k[f"{side}_hand_root"], wrist)
        for finger in ("thumb", "index", "middle", "ring", "pinky"):
            d = [float((k[f"{side}_{finger}{i}"] - wrist).norm()) for i in range(1, 5)]
            assert d == sorted(d) and 0.02 < d[0] and d[3] < 0.25, (side, finger, d)
    body = model(**p, layout="body25_hands")
    assert bool(body.keypoint_valid.all())


def test_bone_axes_flexion(model):
    """Documented for the bending prior: knees and elbows flex about +x of their bone frames."""
    s = model.shape_default[None]
    rest = model.rest_joints(s)[0]
    for bone, end in (("LeftLeg", "LeftFoot"), ("RightLeg", "RightFoot"),
                      ("LeftForeArm", "LeftHand"), ("RightForeArm", "RightHand")):
        local = torch.zeros(1, 30, 3)
        local[0, model.joint_index(bone) - 1, 0] = 0.8
        pose = model.pose_from_bone_axes(local, s)
        assert torch.allclose(model.pose_to_bone_axes(pose, s), local, atol=1e-5)
        j = model(pose, s, torch.zeros(1, 3), torch.zeros(1, 3)).joints[0]
        moved = j[model.joint_index(end)] - rest[model.joint_index(end)]
        if "Leg" in bone:
            assert float(moved[2]) < -0.2  # the foot swings backward
        else:
            parent = model.parents[model.joint_index(bone)]
            d0 = (rest[model.joint_index(end)] - rest[parent]).norm()
            assert float((j[model.joint_index(end)] - j[parent]).norm()) < float(d0) - 0.05


def test_first_call_under_inference_mode_then_autograd():
    """Layout tables built under inference_mode must not break later differentiable calls."""
    from smplify.body.anny_model import AnnyBody

    m = AnnyBody()
    with torch.inference_mode():
        m(**m.zero_params(1), layout="h36m17")
    p = m.zero_params(1)
    p["pose"].requires_grad_(True)
    m(**p, layout="h36m17").keypoints.sum().backward()
    assert p["pose"].grad is not None


def test_proportions_move_their_lengths_and_old_shapes_still_load(model):
    """Each proportion changes its own length (+1 longer, -1 shorter); a 6-value shape (results
    from before the proportions) poses like the same phenotypes with proportions 0."""
    s = model.shape_default[None].repeat(3, 1)
    k = model.shape_names.index("thigh_length")
    s[1, k], s[2, k] = 1.0, -1.0
    j = model.rest_joints(s)
    hip, knee = model.joint_index("LeftUpLeg"), model.joint_index("LeftLeg")
    thigh = (j[:, hip] - j[:, knee]).norm(dim=-1)
    assert float(thigh[1] - thigh[0]) > 0.05 and float(thigh[0] - thigh[2]) > 0.03
    sh, el = model.joint_index("LeftArm"), model.joint_index("LeftForeArm")
    assert torch.allclose(j[:, sh] - j[:, el], j[:1, sh] - j[:1, el], atol=1e-5)  # arms untouched
    p = _params(model, B=2)
    p["shape"][:, 6:] = 0
    full = model(**p, layout="coco17").keypoints
    old = model(**{**p, "shape": p["shape"][:, :6]}, layout="coco17").keypoints
    assert torch.allclose(full, old)
