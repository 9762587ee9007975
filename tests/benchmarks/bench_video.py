"""Video benchmark (issue 7 acceptance): per-frame vs sequence fitting on two real clips.

Clips (BSD-3, from ``../shared``; skipped when absent): ``pose2sim/single_person_cam01.mp4`` (one
person, 100 frames, 1080x1920, 60 fps) and ``sports2d/two_people.mp4`` (two people, 230 frames).
BlazePose keypoints are detected once per clip (timed, cached under ``--cache``), then both fits
use the same keypoints:

- per-frame: :func:`smplify.fitting.fitter.fit_people` on every frame alone (4 orientation
  hypotheses, the full single-image schedule), people linked by the same tracker;
- sequence: :func:`smplify.video.run.fit_video` (tracking, windows, shared shape, smoothness).

Printed per clip and method: fitting throughput in frames/s (wall, and per CPU second of the
fitting thread, which is what a quiet 2-core machine gives; the machine this was developed on is
shared, see the load average printed), end-to-end frames/s (decode + detect + fit + files,
without / with the overlay video), jitter = mean 3D keypoint acceleration (COCO-17, camera
frame) in mm/frame^2 over each track's consecutive detected frames, and the median 2D
reprojection error in px over the detected keypoints (conf > 0.05) the fit used.

    python tests/benchmarks/bench_video.py                    # both clips, per-frame on 60 frames
    python tests/benchmarks/bench_video.py --clips single --per-frame-frames 100
    python tests/benchmarks/bench_video.py --clips single --per-frame-frames 0 --e2e-frames 0 \
        --max-people 10 --detect-every 1,10     # the CLI's detector, tracking mode against none
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT / ".." / "shared" / "data" / "video"
CLIPS = {"single": (SHARED / "pose2sim" / "single_person_cam01.mp4", 1),
         "two": (SHARED / "sports2d" / "two_people.mp4", 4)}


class CachedDetector:
    """Returns pre-computed detections in call order (one call per frame, frames in order)."""

    name = "blazepose"

    def __init__(self, table):
        self.table, self.i = table, 0

    def detect(self, image, image_path=None):
        out = self.table[self.i] if self.i < len(self.table) else []
        self.i += 1
        return out


def detect_all(path: Path, max_people: int, cache: Path, every: int = 1, **options) -> tuple[list, float]:
    """Every frame's people; ``every`` > 1: in the video path's tracking mode (TrackedDetector);
    ``options``: the detector's (e.g. ``tta="none"``), cached apart."""
    import cv2

    from smplify.detectors.registry import create_detector
    from smplify.video.tracked_detection import TrackedDetector

    opts = "".join(f"_{k}-{v}" for k, v in sorted(options.items())).replace("+", "")
    f = cache / f"{path.stem}_kp{max_people}{f'_every{every}' if every > 1 else ''}{opts}.pkl"
    if f.exists():
        d = pickle.loads(f.read_bytes())
        return d["people"], d["s_per_frame"]
    det = create_detector("blazepose", max_people=max_people, **options)
    det = TrackedDetector(det, every) if every > 1 else det
    cap = cv2.VideoCapture(str(path))
    people, t = [], 0.0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        t0 = time.perf_counter()
        people.append(det.detect(img))
        t += time.perf_counter() - t0
    s = t / max(len(people), 1)
    cache.mkdir(parents=True, exist_ok=True)
    f.write_bytes(pickle.dumps({"people": people, "s_per_frame": s}))
    return people, s


def jitter_mm(frames: np.ndarray, xyz: np.ndarray) -> list[float]:
    """Per-frame accelerations (mm/frame^2, mean over keypoints) over consecutive frame triples."""
    out = []
    for i in range(2, len(frames)):
        if frames[i] - frames[i - 2] == 2 and frames[i - 1] - frames[i - 2] == 1:
            a = xyz[i] - 2 * xyz[i - 1] + xyz[i - 2]
            out.append(float(np.linalg.norm(a, axis=-1).mean() * 1000))
    return out


def per_frame(body, people, cam, cfg, n_frames: int):
    """Per-frame fits of the first ``n_frames`` frames; returns metrics."""
    import torch

    from smplify.camera import project_points
    from smplify.fitting.fitter import fit_people
    from smplify.video.sequence_fit import keypoints_in_layout
    from smplify.video.tracking import Tracker

    tr = Tracker()
    tracks: dict[int, list] = {}
    errs = []
    c0, t0 = time.thread_time(), time.perf_counter()
    for i in range(min(n_frames, len(people))):
        ps = tr.update(list(people[i]), i)
        if not ps:
            continue
        res = fit_people(body, ps, cam, cfg)
        for kp, p in zip(ps, res.people):
            if not p.ok:
                continue
            fl = "blazepose33"
            prm = {k: np.asarray(v)[None] for k, v in p.params().items()}
            xyz_fl, _ = keypoints_in_layout(body, prm, kp.layout, fl)
            with torch.no_grad():
                uv = project_points(torch.as_tensor(xyz_fl), cam.K_tensor()[None]).numpy()[0]
            used = kp.conf > cfg.data.min_conf
            errs += np.linalg.norm(uv - kp.xy, axis=-1)[used].tolist()
            tracks.setdefault(kp.track_id, []).append((i, p.keypoints3d_coco17))
    cpu, wall = time.thread_time() - c0, time.perf_counter() - t0
    jit = []
    for rows in tracks.values():
        jit += jitter_mm(np.array([r[0] for r in rows]), np.stack([r[1] for r in rows]))
    n = min(n_frames, len(people))
    return {"fit_fps": n / wall, "fit_fps_cpu": n / cpu, "jitter": float(np.mean(jit)), "err2d": float(np.median(errs)),
            "frames": n}


def sequence_metrics(out: Path, n_frames: int | None = None):
    jit, errs = [], []
    for f in sorted(out.glob("track_*.npz")):
        z = np.load(f)
        keep = z["detected"] & ((z["frame_index"] < n_frames) if n_frames else True)
        fi = z["frame_index"][keep]
        jit += jitter_mm(fi, z["keypoints3d_coco17"][keep])
        used = z["keypoints2d_conf"][keep] > 0
        errs += np.linalg.norm(z["keypoints2d_fit"][keep] - z["keypoints2d"][keep], axis=-1)[used].tolist()
    return float(np.mean(jit)) if jit else float("nan"), float(np.median(errs)) if errs else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", default="single,two")
    ap.add_argument("--per-frame-frames", type=int, default=60, help="frames fitted one by one (slow)")
    ap.add_argument("--window", type=int, default=20)
    ap.add_argument("--e2e-frames", type=int, default=40, help="frames of the end-to-end runs (real BlazePose)")
    ap.add_argument("--detect-every", default="1",
                    help="comma list: the sequence fit on keypoints detected in tracking mode with each "
                         "(1: the person detector on every frame)")
    ap.add_argument("--max-people", type=int, default=None, help="BlazePose max_people for every clip "
                    "(default: 1 for single, 4 for two; the CLI's is 10)")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "smplify_bench_video"))
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from smplify.body.registry import load_body_model
    from smplify.camera import Camera
    from smplify.fitting.config import FitConfig
    from smplify.video.run import fit_video

    print(f"load average: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; torch threads 1")
    body = load_body_model("anny")
    cfg = FitConfig()
    cache = Path(args.cache)
    for name in args.clips.split(","):
        path, maxp = CLIPS[name]
        maxp = args.max_people or maxp
        if not path.exists():
            print(f"{name}: {path} not found, skipped")
            continue
        people, s_det = detect_all(path, maxp, cache)
        import cv2

        cap = cv2.VideoCapture(str(path))
        W, H = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        cap.release()
        cam = Camera.from_fov(W, H)
        n_pf = min(args.per_frame_frames, len(people))
        print(f"\n== {name}: {path.name}, {len(people)} frames {W}x{H}; BlazePose {1 / s_det:.2f} frames/s "
              f"(max_people={maxp})")
        for every in [int(e) for e in args.detect_every.split(",")]:
            kp_seq, s_seq = (people, s_det) if every == 1 else detect_all(path, maxp, cache, every)
            with tempfile.TemporaryDirectory() as td:
                out = Path(td) / "seq"
                s = fit_video(path, out, detector=CachedDetector(kp_seq), model=body, window=args.window, config=cfg,
                              overlay=False, progress=False)
                jit_all, err_all = sequence_metrics(out)
                jit_n, err_n = sequence_metrics(out, n_pf)
                print(f"sequence (detect every {every}, BlazePose {1 / s_seq:.2f} frames/s): "
                      f"fit {s['fit_fps']:6.2f} frames/s wall, {s['fit_fps_cpu']:6.2f} per CPU-s | "
                      f"all {len(people)} frames: jitter {jit_all:6.2f} mm/frame^2, 2D median {err_all:5.2f} px | "
                      f"first {n_pf}: jitter {jit_n:6.2f}, 2D {err_n:5.2f} px | tracks {sorted(s['tracks'])}")
        if n_pf:
            pf = per_frame(body, people, cam, cfg, n_pf)
            print(f"per-frame: fit {pf['fit_fps']:6.2f} frames/s wall, {pf['fit_fps_cpu']:6.2f} per CPU-s | "
                  f"first {n_pf}: jitter {pf['jitter']:6.2f} mm/frame^2, 2D median {pf['err2d']:5.2f} px")
            print(f"sequence vs per-frame (first {n_pf} frames): jitter / {pf['jitter'] / jit_n:.1f}, "
                  f"2D error x {err_n / pf['err2d']:.3f}, fitting speed x {s['fit_fps_cpu'] / pf['fit_fps_cpu']:.0f}")
        if args.e2e_frames > 0:
            n = args.e2e_frames
            for ov in (False, True):
                with tempfile.TemporaryDirectory() as td:
                    from smplify.detectors.registry import create_detector

                    t0 = time.perf_counter()
                    s = fit_video(path, Path(td) / "e2e", detector=create_detector("blazepose", max_people=maxp),
                                  model=body, window=args.window, end=n, config=cfg, overlay=ov, progress=False)
                    dt = time.perf_counter() - t0
                print(f"end to end ({n} frames, BlazePose, overlay {'on' if ov else 'off'}): {n / dt:.2f} frames/s")
        if n_pf:
            print(f"per-frame end to end (estimate: decode+detect then per-frame fit): "
                  f"{1 / (s_det + 1 / pf['fit_fps']):.2f} frames/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
