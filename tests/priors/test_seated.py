"""Seated variants: the hips and knees land in their seated ranges, the upper body is the corpus'."""

import numpy as np
import pytest
import torch

from smplify.priors.seated import LEG_JOINTS, SEATED_RANGES_DEG, add_seated, seated_variants


@pytest.fixture(scope="module")
def body():
    from smplify.body.registry import load_body_model

    return load_body_model("anny")


def _angle(u, v):
    return np.degrees(np.arccos(np.clip((u * v).sum(-1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1), -1, 1)))


@pytest.mark.parametrize("kind", ["chair", "floor"])
def test_hips_and_knees_are_seated(body, kind):
    names = list(body.joint_names)
    src = np.zeros((5, len(names) - 1, 3), np.float32)
    src[:, names.index("LeftArm") - 1] = [0.0, 0.0, 0.7]
    pose = seated_variants(src, names[1:], kind, np.random.default_rng(0), 40)
    with torch.no_grad():
        j = body(torch.as_tensor(pose), body.shape_default[None], torch.zeros(40, 3), torch.zeros(40, 3)).joints.numpy()
    down = j[:, names.index("Hips")] - j[:, names.index("Neck")]
    (h0, h1), (k0, k1) = SEATED_RANGES_DEG[kind]
    for side in ("Left", "Right"):
        hip, knee, foot = (j[:, names.index(f"{side}{b}")] for b in ("UpLeg", "Leg", "Foot"))
        flex = _angle(knee - hip, down)
        assert (flex > h0 - 20).all() and (flex < h1 + 20).all()        # the rest pose's own bend aside
        bend = _angle(foot - knee, knee - hip)
        assert (bend > k0 - 15).all() and (bend < k1 + 15).all()
    keep = [i for i, n in enumerate(names[1:]) if n not in LEG_JOINTS]
    assert np.allclose(pose[:, keep], src[0, keep])


def test_add_seated_appends_clips_per_split():
    rng = np.random.default_rng(0)
    names = np.array(["LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg", "Spine"])
    corpus = {"pose": rng.normal(size=(30, 5, 3)).astype(np.float32), "global_orient": np.zeros((30, 3), np.float32),
              "joint_names": names, "clip": np.repeat(np.arange(3), 10).astype(np.int16), "frame": np.arange(30),
              "clip_names": np.array(["a", "b", "c"]), "clip_split": np.array(["train", "val", "test"]), "fps": 30.0}
    out = add_seated(corpus, rng, per_kind=20)
    assert len(out["pose"]) == 30 + 2 * (20 + 2 + 2)
    split = out["clip_split"][out["clip"]]
    assert (split == "train").sum() == 10 + 40 and list(out["clip_names"][3:5]) == ["seated_chair", "seated_chair_val"]
