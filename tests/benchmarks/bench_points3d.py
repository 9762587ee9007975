"""BlazePose's 3D points (``Keypoints2D.points3d``) against Human3.6M's camera-frame 3D truth.

    python tests/benchmarks/bench_points3d.py

Needs ``../shared`` (evaluation-only Human3.6M frames; skips without it). Per frame, over 12 bones
(upper and lower arms and legs, shoulders, hips, both flanks): the median angle between the
detector's bone vector and the truth's, with nothing aligned (so it measures whether the points
are in the camera's axes, as ``frame="camera_axes"`` says), the same with x or with z mirrored
(both must be worse, else an axis is flipped), and the median bone-length ratio (BlazePose's
world landmarks are metric for an average-sized body).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from smplify.detectors.blazepose import BlazePoseDetector
from smplify.keypoints import Keypoints3D

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "h36m"
BONES = [("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("right_hip", "right_knee"),
         ("right_knee", "right_ankle"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
         ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("left_shoulder", "right_shoulder"),
         ("left_hip", "right_hip"), ("left_hip", "left_shoulder"), ("right_hip", "right_shoulder")]


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def main() -> int:
    path = SHARED / "test_h36m_body3d.npz"
    if not path.is_file():
        print(f"skipped: {path} not found (evaluation data lives in ../shared)")
        return 0
    d = np.load(path, allow_pickle=True)
    det = BlazePoseDetector(max_people=1)
    print(f"BlazePose world landmarks vs Human3.6M camera-frame truth, {len(BONES)} bones per frame")
    print(f"{'frame':6s} {'angle':>7s} {'x mirrored':>11s} {'z mirrored':>11s} {'length ratio':>13s}")
    rows = []
    for k, name in enumerate(d["imgname"]):
        people = det.detect(cv2.imread(str(SHARED / name)))
        if not people:
            print(f"{name.split('/')[0]:6s} nobody found")
            continue
        got, _ = people[0].points3d.bone_vectors(BONES)
        truth = Keypoints3D("h36m17", d["S"][k, :, :3], np.ones(17), frame="camera")
        want, _ = truth.bone_vectors(BONES)
        row = [np.median(_angles(got, want)), np.median(_angles(got * [-1, 1, 1], want)),
               np.median(_angles(got * [1, 1, -1], want)),
               np.median(np.linalg.norm(got, axis=1) / np.linalg.norm(want, axis=1))]
        rows.append(row)
        print(f"{name.split('/')[0]:6s} {row[0]:6.1f}d {row[1]:10.1f}d {row[2]:10.1f}d {row[3]:13.2f}")
    m = np.median(np.array(rows), axis=0)
    print(f"{'median':6s} {m[0]:6.1f}d {m[1]:10.1f}d {m[2]:10.1f}d {m[3]:13.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
