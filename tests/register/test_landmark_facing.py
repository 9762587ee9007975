"""The automatic landmarks' labelling is settled by the body's front (nose and toes), so a
single-view depth scan seen from the front does not come out mirrored front to back."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from smplify.register.landmarks import LANDMARK_NAMES  # noqa: E402
from smplify.register.landmarks_auto import FLIP, _chirality_flip  # noqa: E402

_I = {n: i for i, n in enumerate(LANDMARK_NAMES)}


def _standing(face_deg: float) -> np.ndarray:
    """BlazePose-33 points of a body facing +z (its left +x), the ears placed so that the
    ears -> nose direction is ``face_deg`` off the front (a hidden ear on a depth scan)."""
    X = np.full((len(LANDMARK_NAMES), 3), np.nan)
    for side, x in (("left", 0.18), ("right", -0.18)):
        X[_I[f"{side}_shoulder"]] = (x, 1.45, 0.0)
        X[_I[f"{side}_hip"]] = (0.6 * x, 0.95, 0.0)
        X[_I[f"{side}_heel"]] = (0.5 * x, 0.05, -0.03)
        X[_I[f"{side}_foot_index"]] = (0.5 * x, 0.02, 0.15)
    X[_I["nose"]] = (0.0, 1.65, 0.10)
    a = math.radians(face_deg)
    X[_I["left_ear"]] = X[_I["nose"]] - 0.1 * np.array([math.sin(a), 0.0, math.cos(a)])
    return X


def test_feet_outvote_a_sideways_head():
    # the ears -> nose direction 107 degrees off, as measured on depth scans seen from the front:
    # on its own it called the right labelling mirrored
    X = _standing(-107.0)
    assert not _chirality_flip(X)
    assert _chirality_flip(X[FLIP])
    assert not _chirality_flip(_standing(0.0)) and _chirality_flip(_standing(0.0)[FLIP])


@pytest.fixture(scope="module")
def body():
    from smplify.body import load_body_model

    return load_body_model("anny")


def test_depth_scan_seen_from_the_front_is_not_mirrored(body, tmp_path):
    """A test-split subject whose depth scan (from 55 degrees off its front) came out facing
    away by 168 degrees when the nose alone settled the labelling."""
    import cv2
    import synth_scans as ss

    from smplify.register.inputs import read_scan
    from smplify.register.landmarks_auto import detect_landmarks
    from smplify.register.pipeline import body_facing

    (s,), rng = ss.test_subjects(body, 1, seed=3)
    d = ss.depth_scan(s, rng)
    path = tmp_path / "front.png"
    cv2.imwrite(str(path), np.round(d["depth"] * 1000).astype(np.uint16))
    c = d["camera"]
    scan = read_scan(path, intrinsics=f"{c.fx},{c.fy},{c.cx},{c.cy}")
    with torch.no_grad():
        j = body(*(torch.tensor(v)[None].float() for v in (s.pose, s.shape, s.global_orient, s.transl))).joints[0]
    truth = body_facing(body, ((j.double().numpy() - d["eye"]) @ d["R"].T) @ scan.rotation.T)
    lm = detect_landmarks(scan)
    assert lm is not None
    X = np.where(lm.weight[:, None] > 0, lm.points, np.nan)
    left = np.nansum([X[_I["left_shoulder"]] - X[_I["right_shoulder"]], X[_I["left_hip"]] - X[_I["right_hip"]]], 0)
    front = np.cross(left, [0.0, 1.0, 0.0])
    front[1] = 0.0
    cos = front @ truth / np.linalg.norm(front) / np.linalg.norm(truth)
    assert cos > math.cos(math.radians(45)), f"landmarks face {math.degrees(math.acos(cos)):.0f} deg off"
