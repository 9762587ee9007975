"""MediaPipe Pose's world landmarks (its metric 3D) on the shared frames, the peer of bench_e2e.py.

Not part of the package and not run by the tests: it needs mediapipe 0.10.21 in its own venv
(made as ``mediapipe_reference.py`` says)::

    /tmp/bp/mpvenv/bin/python tests/benchmarks/mediapipe_world.py --out /tmp/bp/mp_world.npz
    python tests/benchmarks/bench_e2e.py --mediapipe /tmp/bp/mp_world.npz

Runs ``Pose(static_image_mode=True, model_complexity=1)`` (the same BlazePose-full landmark model
the package bundles) on the shared Human3.6M frames, and on every ``--every``-th frame of the
shared pose2sim single-person clip; stores per image ``<name>`` a ``(33, 6)`` array: the world
landmarks x, y, z (metres, mid-hip origin, camera axes), the image landmarks x, y (pixels) and the
visibility. Video frames are named ``pose2sim_single_<index:04d>``.
"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT / ".." / "shared" / "data"


def _run(pose, img) -> np.ndarray | None:
    h, w = img.shape[:2]
    res = pose.process(np.ascontiguousarray(img[:, :, ::-1]))
    if not res.pose_world_landmarks:
        return None
    wl, il = res.pose_world_landmarks.landmark, res.pose_landmarks.landmark
    return np.array([[a.x, a.y, a.z, b.x * w, b.y * h, b.visibility] for a, b in zip(wl, il)], np.float32)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="/tmp/bp/mp_world.npz")
    ap.add_argument("--every", type=int, default=5, help="every N-th frame of the pose2sim clip")
    args = ap.parse_args()
    from mediapipe.python.solutions import pose as mp_pose

    out = {}
    with mp_pose.Pose(static_image_mode=True, model_complexity=1) as pose:
        for f in sorted(glob.glob(str(SHARED / "h36m" / "*" / "*" / "*.jpg"))):
            r = _run(pose, cv2.imread(f))
            if r is not None:
                out[Path(f).name] = r
        cap = cv2.VideoCapture(str(SHARED / "video" / "pose2sim" / "single_person_cam01.mp4"))
        i = 0
        while True:
            ok, img = cap.read()
            if not ok:
                break
            if i % args.every == 0:
                r = _run(pose, img)
                if r is not None:
                    out[f"pose2sim_single_{i:04d}"] = r
            i += 1
    np.savez(args.out, **out)
    print(f"{len(out)} images with a pose -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
