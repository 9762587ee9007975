"""Synthetic videos for the video tests: frames that carry their own number, and a detector
that returns known keypoints for a frame number (no BlazePose, so tests are fast and exact).

Each frame has its number written as a 12-bit binary code of 8x8 black/white blocks along the
top row, which survives JPEG/MJPG compression; :class:`SyntheticDetector` reads it back and
returns that frame's people: anny bodies walking, projected to COCO-17.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

W, H = 320, 240
BITS = 12
BLOCK = 8


def stamp(img: np.ndarray, index: int) -> np.ndarray:
    for b in range(BITS):
        v = 255 if (index >> b) & 1 else 0
        img[0:BLOCK, b * BLOCK:(b + 1) * BLOCK] = v
    return img


def read_stamp(img: np.ndarray) -> int:
    n = 0
    for b in range(BITS):
        if img[1:BLOCK - 1, b * BLOCK + 1:(b + 1) * BLOCK - 1].mean() > 127:
            n |= 1 << b
    return n


def frame_image(index: int) -> np.ndarray:
    img = np.full((H, W, 3), 90, np.uint8)
    img[BLOCK + 4:, :, 1] = 110 + (index * 7) % 60
    return stamp(img, index)


def people_keypoints(n_frames: int, n_people: int = 1, seed: int = 0):
    """``[frame][person] -> (xy (17, 2), conf (17,))`` of anny bodies walking across the image."""
    import torch

    from smplify.body.registry import load_body_model
    from smplify.camera import Camera, project_points
    from smplify.fitting.init import yaw_rotvec

    body = load_body_model("anny")
    cam = Camera.from_fov(W, H)
    rng = np.random.default_rng(seed)
    out = [[] for _ in range(n_frames)]
    for p in range(n_people):
        t = np.arange(n_frames, dtype=np.float32)
        prm = body.zero_params(n_frames)
        prm["global_orient"] = yaw_rotvec(torch.full((n_frames,), 0.3 * (p - 0.5)))
        x0 = -0.9 + 1.8 * p if n_people > 1 else -0.4
        prm["transl"] = torch.as_tensor(np.stack([x0 + 0.02 * t * (1 - 2 * p if n_people > 1 else 1),
                                                  0.1 + 0 * t, 6.0 + 0 * t], 1), dtype=torch.float32)
        with torch.no_grad():
            kp = body(**prm, layout="coco17").keypoints
            uv = project_points(kp, cam.K_tensor().expand(n_frames, 3, 3)).numpy()
        uv = uv + rng.normal(0, 0.7, uv.shape)
        for i in range(n_frames):
            out[i].append((uv[i].astype(np.float32), np.full(17, 0.9, np.float32)))
    return out


@dataclasses.dataclass
class SyntheticDetector:
    """Returns the known people of the frame whose number is stamped in the image."""

    table: list
    name: str = "synthetic"

    def detect(self, image, image_path=None):
        from smplify.keypoints import Keypoints2D

        i = read_stamp(image)
        return [Keypoints2D("coco17", xy, conf) for xy, conf in self.table[i]]


def write_frames(folder: Path, n: int, ext: str = ".png") -> list[Path]:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        p = folder / f"frame_{i:04d}{ext}"
        cv2.imwrite(str(p), frame_image(i))
        paths.append(p)
    return paths


def write_video(path: Path, n: int, fps: float = 10.0) -> Path:
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    for i in range(n):
        w.write(frame_image(i))
    w.release()
    return path


def fast_configs():
    """Light fitter / sequence settings for tests (L2 pose prior, one hypothesis, few iterations)."""
    from smplify.fitting.config import (CameraStageConfig, FitConfig, HypothesesConfig, PriorConfig,
                                        StageConfig)
    from smplify.video.sequence_fit import SequenceConfig

    cfg = FitConfig(priors=PriorConfig(pose_prior="l2", bending=False, shape=False, capsules=False),
                    hypotheses=HypothesesConfig(yaws_deg=(0.0,)), camera=CameraStageConfig(max_iters=10),
                    stages=(StageConfig("s1", weights={"pose_prior": 5.0}, max_iters=10),), hands=False)
    seq = SequenceConfig(first_stages=(StageConfig("f", weights={"pose_prior": 2.0, "smoothness": 1.0}, max_iters=8),),
                         stages=(StageConfig("w", weights={"pose_prior": 2.0, "smoothness": 1.0},
                                             optimize=("pose", "global_orient", "transl"), max_iters=6),))
    return cfg, seq
