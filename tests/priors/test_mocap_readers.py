"""ASF/AMC and BVH readers, and the stored corpus."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
import roma
import torch

from smplify.errors import InputFileError
from smplify.priors.asf_amc import read_amc, read_asf
from smplify.priors.bvh import bvh_to_clip, read_bvh
from smplify.priors.mocap import CMU_MB_BONES, CMU_MB_PARENTS

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mocap" / "cmu"
DATA = Path(__file__).resolve().parents[2] / "priors" / "data"

ASF = """:version 1.10
:units
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name lfemur
     direction 0.34202 -0.939693 0
     length 7.0
     axis 0 0 20  XYZ
    dof rx ry rz
  end
  begin
     id 2
     name ltibia
     direction 0.34202 -0.939693 0
     length 7.0
     axis 0 0 20  XYZ
    dof rx
  end
:hierarchy
  begin
    root lfemur
    lfemur ltibia
  end
"""
AMC = """:FULLY-SPECIFIED
:DEGREES
1
root 1 2 3 0 90 0
lfemur -30 0 0
ltibia 45
2
root 1 2 3 0 0 0
lfemur 0 0 0
ltibia 0
"""


def _rot(axis, deg):
    return roma.rotvec_to_rotmat(torch.tensor(axis, dtype=torch.float64) * np.deg2rad(deg)).numpy()


def test_asf_amc_global_rotations(tmp_path):
    (tmp_path / "s.asf").write_text(ASF)
    with gzip.open(tmp_path / "s_01.amc.gz", "wt") as f:
        f.write(AMC)
    sk = read_asf(tmp_path / "s.asf")
    assert sk.names == ("root", "lfemur", "ltibia")
    clip = read_amc(tmp_path / "s_01.amc.gz", sk)
    assert clip.bones == ("Hips", "LeftUpLeg", "LeftLeg") and clip.num_frames == 2
    np.testing.assert_allclose(clip.root_position[0], np.array([1, 2, 3]) * 0.0254 / 0.45)
    G = clip.global_rotmat
    np.testing.assert_allclose(G[0, 0], _rot([0, 1, 0], 90), atol=1e-9)
    C = _rot([0, 0, 1], 20)
    femur = _rot([0, 1, 0], 90) @ C @ _rot([1, 0, 0], -30) @ C.T
    np.testing.assert_allclose(G[0, 1], femur, atol=1e-9)
    np.testing.assert_allclose(G[0, 2], femur @ C @ _rot([1, 0, 0], 45) @ C.T, atol=1e-9)
    np.testing.assert_allclose(G[1], np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(clip.rest_directions[1], [0.34202, -0.939693, 0], atol=1e-5)


BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT LeftUpLeg
  {
    OFFSET 1 -1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -4 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 0 -4 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 9 0 10 20 30 40 50 60 0 0 90
0 9 0 0 0 0 0 0 0 0 0 0
"""


def test_bvh_channels_and_chain(tmp_path):
    p = tmp_path / "x.bvh"
    p.write_text(BVH)
    m = read_bvh(p)
    assert [j.name for j in m.joints] == ["Hips", "LeftUpLeg", "LeftLeg"]
    assert abs(m.frame_time - 1 / 30) < 1e-4
    clip = bvh_to_clip(m, unit_m=0.01)
    assert clip.bones == ("Hips", "LeftUpLeg", "LeftLeg") and abs(clip.fps - 30) < 1e-2
    np.testing.assert_allclose(clip.root_position[0], [0, 0.09, 0])
    root = _rot([0, 0, 1], 10) @ _rot([0, 1, 0], 20) @ _rot([1, 0, 0], 30)
    hip = _rot([0, 0, 1], 40) @ _rot([1, 0, 0], 50) @ _rot([0, 1, 0], 60)
    G = clip.global_rotmat
    np.testing.assert_allclose(G[0, 0], root, atol=1e-9)
    np.testing.assert_allclose(G[0, 1], root @ hip, atol=1e-9)
    np.testing.assert_allclose(G[0, 2], root @ hip @ _rot([1, 0, 0], 90), atol=1e-9)
    np.testing.assert_allclose(clip.rest_directions[1], [0, -1, 0])  # to the child's head


def test_malformed_files_raise(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n")
    with pytest.raises(InputFileError, match="bad.bvh"):
        read_bvh(bad)
    (tmp_path / "s.asf").write_text(ASF)
    amc = tmp_path / "t.amc"
    amc.write_text(":DEGREES\n1\nroot 0 0 0 0 0 0\n2\nlfemur 0 0 0\n")
    with pytest.raises(InputFileError, match="t.amc"):
        read_amc(amc, read_asf(tmp_path / "s.asf"))
    with pytest.raises(InputFileError, match="missing.asf"):
        read_asf(tmp_path / "missing.asf")


def test_cmu_mb_tree():
    assert len(CMU_MB_BONES) == 31 and CMU_MB_PARENTS[0] == -1
    assert all(CMU_MB_PARENTS[i] < i for i in range(1, 31))
    assert CMU_MB_BONES[CMU_MB_PARENTS[CMU_MB_BONES.index("RightForeArm")]] == "RightArm"


@pytest.mark.shared
@pytest.mark.skipif(not SHARED.exists(), reason="needs ../shared mocap data")
def test_real_cmu_files_walk():
    sk = read_asf(SHARED / "asfamc" / "02" / "02.asf")
    clip = read_amc(SHARED / "asfamc" / "02" / "02_01.amc.gz", sk)
    assert clip.bones == CMU_MB_BONES and clip.num_frames == 343
    # walking: the two thighs swing in antiphase, forward/back, never far from vertical
    d = np.einsum("fij,j->fi", clip.global_rotmat[:, 2], clip.rest_directions[2])
    e = np.einsum("fij,j->fi", clip.global_rotmat[:, 27], clip.rest_directions[27])
    root_fwd = clip.global_rotmat[:, 0, :, 2]
    fl, fr = (d * root_fwd).sum(1), (e * root_fwd).sum(1)
    assert np.corrcoef(fl, fr)[0, 1] < -0.5 and fl.max() > 0.3 and fl.min() < -0.1
    bvh = bvh_to_clip(read_bvh(SHARED / "bvh" / "131_01.bvh.gz"))
    assert bvh.bones == CMU_MB_BONES and bvh.num_frames == 994 and abs(bvh.fps - 120) < 0.1


def test_shipped_corpus_split_by_file():
    from smplify.priors.corpus import load_corpus, load_raw_corpus

    raw = load_raw_corpus("all")
    assert raw["rot"].shape[1:] == (31, 3) and np.isfinite(raw["rot"]).all()
    split = raw["clip_split"][raw["clip"]]
    assert set(split) == {"train", "val", "test"}
    for s in ("train", "val", "test"):  # no motion file in two splits
        clips = set(raw["clip"][split == s])
        assert clips.isdisjoint(set(raw["clip"][split != s]))
    pose, glob = load_corpus("test", with_global=True)
    assert pose.shape == ((split == "test").sum(), 30, 3) and glob.shape == (len(pose), 3)
    credits = (DATA / "CREDITS.md").read_text()
    assert "mocap.cs.cmu.edu" in credits
    for name in raw["clip_names"][raw["clip_split"] == "test"]:
        assert name in credits.split("**test**")[1]
