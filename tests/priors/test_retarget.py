"""Retargeting the skeleton-agnostic corpus onto anny cmu_mb and an SMPL-like tree."""

from __future__ import annotations

import numpy as np
import pytest
import roma
import torch

from smplify.priors.corpus import load_corpus, load_raw_corpus
from smplify.priors.mocap import CMU_MB_BONES, CMU_MB_PARENTS, T_POSE_DIRECTIONS
from smplify.priors.pose_prior import mirror_pose
from smplify.priors.retarget import (SMPL_JOINTS, SMPL_TO_CMU_MB, rest_directions, retarget)

T = np.stack([T_POSE_DIRECTIONS[b] for b in CMU_MB_BONES])


def _posed_dirs(rot_aa: np.ndarray, bones) -> np.ndarray:
    """Mocap posed direction ``G_T t`` of each named cmu_mb bone, ``(N, n, 3)``."""
    idx = [CMU_MB_BONES.index(b) for b in bones]
    G = roma.rotvec_to_rotmat(torch.as_tensor(rot_aa[:, idx], dtype=torch.float64)).numpy()
    return np.einsum("nbij,bj->nbi", G, T[idx])


def _angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.rad2deg(np.arccos(np.clip((a * b).sum(-1), -1, 1)))


def test_tpose_onto_tpose_rig_is_zero():
    rot = np.zeros((2, 31, 3))
    pose, glob = retarget(rot, CMU_MB_BONES, CMU_MB_PARENTS, T)
    assert pose.shape == (2, 30, 3) and np.abs(pose).max() < 1e-6 and np.abs(glob).max() < 1e-6


def _fk(pose, glob, parents):
    L = roma.rotvec_to_rotmat(torch.as_tensor(np.concatenate([glob[:, None], pose], 1),
                                              dtype=torch.float64)).numpy()
    G = np.zeros_like(L)
    for j in range(L.shape[1]):
        G[:, j] = L[:, j] if parents[j] < 0 else G[:, parents[j]] @ L[:, j]
    return G


def _smpl_like_skeleton():
    """An SMPL-like T-pose skeleton (+x the body's left), joints in SMPL's order."""
    parents = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
                        20, 21])
    heads = np.zeros((24, 3))
    off = {1: (0.09, -0.08, 0), 4: (0, -0.38, 0), 7: (0, -0.4, 0), 10: (0, -0.05, 0.12),
           3: (0, 0.1, 0), 6: (0, 0.13, 0), 9: (0, 0.05, 0), 12: (0, 0.2, 0), 15: (0, 0.08, 0.05),
           13: (0.07, 0.11, 0), 16: (0.1, 0.03, 0), 18: (0.26, 0, 0), 20: (0.25, 0, 0),
           22: (0.08, 0, 0)}
    for j in range(1, 24):
        o = off.get(j)
        if o is None:  # the right side mirrors the left
            o = np.array(off[j - 1]) * [-1, 1, 1]
        heads[j] = heads[parents[j]] + o
    return parents, heads


def test_smpl_tree_directions_follow_mocap():
    parents, heads = _smpl_like_skeleton()
    dirs = rest_directions(SMPL_JOINTS, parents, heads)
    raw = load_raw_corpus("test")["rot"][::97]
    pose, glob = retarget(raw, SMPL_JOINTS, parents, dirs, SMPL_TO_CMU_MB)
    assert pose.shape == (len(raw), 23, 3)
    G = _fk(pose, glob, parents)
    check = ["left_hip", "left_knee", "right_knee", "left_shoulder", "right_elbow", "spine2"]
    idx = [SMPL_JOINTS.index(n) for n in check]
    posed = np.einsum("nbij,bj->nbi", G[:, idx], dirs[idx])
    want = _posed_dirs(raw, [SMPL_TO_CMU_MB[n] for n in check])
    assert _angle_deg(posed, want).max() < 0.5


class _FakeSmplBody:
    """Duck-typed BodyModel: SMPL joint names, rest joints from the synthetic skeleton."""

    name = "smpl"
    joint_names = SMPL_JOINTS

    def __init__(self):
        self.parents, self.heads = _smpl_like_skeleton()

    def zero_params(self, b):
        return {"pose": torch.zeros(b, 23, 3), "shape": torch.zeros(b, 10),
                "global_orient": torch.zeros(b, 3), "transl": torch.zeros(b, 3)}

    def __call__(self, pose, shape, global_orient, transl):
        class Out:
            joints = torch.as_tensor(self.heads, dtype=torch.float32)[None]
        return Out()


def test_retarget_corpus_onto_smpl_body():
    from smplify.priors.retarget import retarget_corpus

    pose, glob = retarget_corpus(_FakeSmplBody(), "val")
    assert pose.shape == (len(load_corpus("val")), 23, 3) and glob.shape == (len(pose), 3)
    assert np.isfinite(pose).all()


@pytest.fixture(scope="module")
def anny():
    from smplify.body.registry import load_body_model

    try:
        return load_body_model("anny")
    except Exception as exc:  # noqa: BLE001 - no anny cache on this machine
        pytest.skip(f"anny unavailable: {exc}")


@pytest.mark.slow
def test_anny_bone_directions_follow_mocap(anny):
    """The shipped retargeted corpus posed on anny points every limb where the mocap does
    (so it is not mirrored: the left thigh goes where the subject's left thigh went)."""
    raw = load_raw_corpus("test")["rot"][::53]
    pose, glob = load_corpus("test", with_global=True)
    pose, glob = pose[::53], glob[::53]
    params = anny.zero_params(len(pose))
    with torch.no_grad():
        out = anny(torch.as_tensor(pose), params["shape"], torch.as_tensor(glob), params["transl"])
    j = out.joints.double().numpy()
    names = anny.joint_names
    pairs = [("LeftUpLeg", "LeftLeg"), ("LeftLeg", "LeftFoot"), ("RightUpLeg", "RightLeg"),
             ("RightLeg", "RightFoot"), ("LeftArm", "LeftForeArm"), ("LeftForeArm", "LeftHand"),
             ("RightArm", "RightForeArm"), ("RightForeArm", "RightHand"), ("Spine", "Spine1")]
    posed = np.stack([j[:, names.index(b)] - j[:, names.index(a)] for a, b in pairs], 1)
    want = _posed_dirs(raw, [a for a, _ in pairs])
    err = _angle_deg(posed, want)
    assert np.median(err) < 2.0 and err.max() < 8.0, err.max()
    assert tuple(names) == CMU_MB_BONES and (np.asarray(anny.parents) == CMU_MB_PARENTS).all()
    # rigid hip bones stay at rest relative to the pelvis
    assert np.abs(pose[:, [names.index("LHipJoint") - 1, names.index("RHipJoint") - 1]]).max() < 1e-3


@pytest.mark.slow
def test_anny_clavicles_follow_the_mocap_from_their_own_rest(anny):
    """The clavicles are retargeted rest-to-rest (REST_RELATIVE_BONES): the corpus' mean pose
    keeps anny's shoulders within 2 cm of their rest height below the neck base. Matching the
    direction of CMU's clavicle, which points 8-26 degrees up at rest, raised them 7 cm."""
    from smplify.fitting.terms import mean_pose

    names = list(anny.joint_names)
    rest = anny.zero_params(2)
    rest["pose"] = torch.stack([torch.zeros_like(mean_pose(anny)), mean_pose(anny)])
    with torch.no_grad():
        j = anny(**rest).joints.numpy()
    y = {n: j[:, names.index(n), 1] for n in ("Neck", "LeftArm", "RightArm")}
    drop = y["Neck"] - 0.5 * (y["LeftArm"] + y["RightArm"])
    assert drop[0] > 0.05  # at rest the shoulders sit 9 cm below the neck base
    assert abs(drop[1] - drop[0]) < 0.02, drop


def test_mirror_is_an_involution():
    pose = load_corpus("val")[:50]
    names = CMU_MB_BONES[1:]
    np.testing.assert_allclose(mirror_pose(mirror_pose(pose, names), names), pose)
    m = mirror_pose(pose, names)
    li, ri = names.index("LeftLeg"), names.index("RightLeg")
    np.testing.assert_allclose(m[:, li, 0], pose[:, ri, 0])
