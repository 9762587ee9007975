"""Landmarks of mediapipe 0.10.21's own Pose solution, as a reference for bench_detector.py.

Not part of the package and not run by the tests: it needs mediapipe itself, in its own venv::

    python3.11 -m venv /tmp/bp/mpvenv
    /tmp/bp/mpvenv/bin/pip install --no-deps mediapipe==0.10.21
    /tmp/bp/mpvenv/bin/pip install absl-py attrs flatbuffers matplotlib "numpy<2" \\
        "opencv-contrib-python-headless<4.11" "protobuf>=4.25.3,<5"
    /tmp/bp/mpvenv/bin/python tests/benchmarks/mediapipe_reference.py --out /tmp/bp/mp_ref.npz
    python tests/benchmarks/bench_detector.py --mediapipe-ref /tmp/bp/mp_ref.npz

It runs ``mediapipe.solutions.pose.Pose(static_image_mode=True, model_complexity=1)`` (the
"full" landmark model, one landmark pass per image, one person) on ``samples/skier.jpg`` and the
shared evaluation images, and stores per image a ``(33, 4)`` array: x, y in pixels (mediapipe's
normalised coordinates times the image size), visibility, presence.
"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="/tmp/bp/mp_ref.npz")
    args = ap.parse_args()
    from mediapipe.python.solutions import pose as mp_pose

    files = [str(ROOT / "samples" / "skier.jpg")]
    files += sorted(glob.glob(str(ROOT / ".." / "shared" / "data" / "images" / "*" / "*.jpg")))
    out = {}
    with mp_pose.Pose(static_image_mode=True, model_complexity=1) as pose:
        for f in files:
            img = cv2.imread(f)
            h, w = img.shape[:2]
            res = pose.process(np.ascontiguousarray(img[:, :, ::-1]))
            if res.pose_landmarks:
                out[Path(f).name] = np.array([[p.x * w, p.y * h, p.visibility, p.presence]
                                              for p in res.pose_landmarks.landmark], np.float32)
    np.savez(args.out, **out)
    print(f"{len(out)} of {len(files)} images with a pose -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
