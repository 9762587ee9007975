"""The end of a video run: ``track_<id>.npz`` from the window checkpoints, the per-frame 2D error
and jitter of every track, and ``summary.png`` (a track timeline, the 2D error, the jitter).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from smplify.camera import project_points
from smplify.errors import ConfigError
from smplify.video import outputs as vout
from smplify.video.checkpoint import WindowCheckpoint, checkpoint_path

__all__ = ["load_windows", "frame_params", "write_tracks", "track_curves", "write_summary_png"]


def load_windows(out: Path, n_win: int) -> list[WindowCheckpoint]:
    """Every window's checkpoint (raises naming the first one missing or damaged)."""
    wins = []
    for w in range(n_win):
        ck = WindowCheckpoint.load(checkpoint_path(out, w))
        if ck is None:
            raise ConfigError(f"window checkpoint {w} in {str(out)!r} is missing or damaged; rerun to redo it")
        wins.append(ck)
    return wins


def frame_params(ckpt: WindowCheckpoint, indices) -> dict[int, list[tuple[int, dict]]]:
    """``{frame index: [(track_id, params), ...]}`` of the window's detected, fitted people;
    ``indices`` maps processed-frame numbers to frame indices."""
    out: dict[int, list] = {}
    for tid, (win, _) in sorted(ckpt.fits.items()):
        for t, s in enumerate(win.steps):
            if win.detected[t]:
                out.setdefault(int(indices[int(s)]), []).append((tid, {k: v[t] for k, v in win.params.items()}))
    return out


def _rows(body, win, cam, indices) -> list[dict]:
    from smplify.video.sequence_fit import keypoints_in_layout

    params = win.params
    xyz_fl, _ = keypoints_in_layout(body, params, win.layout, win.layout)
    xyz_c, _ = keypoints_in_layout(body, params, win.layout, "coco17")
    with torch.no_grad():
        uv = project_points(torch.as_tensor(xyz_fl), cam.K_tensor().expand(len(xyz_fl), 3, 3)).numpy()
    return [{k: params[k][t] for k in params} | {
        "frame_index": int(indices[int(s)]), "detected": bool(win.detected[t]), "keypoints3d": xyz_fl[t],
        "keypoints2d_fit": uv[t], "keypoints3d_coco17": xyz_c[t], "target": win.target[t], "conf": win.conf[t]}
        for t, s in enumerate(win.steps)]


def write_tracks(out: Path, wins: list[WindowCheckpoint], body, cam, indices, fps: float) -> dict[int, dict]:
    """``track_<id>.npz`` of every fitted track; returns their arrays (see
    :func:`smplify.video.outputs.track_arrays`)."""
    rows: dict[int, list] = {}
    layouts: dict[int, str] = {}
    for ck in wins:
        for tid, (win, _) in ck.fits.items():
            layouts[tid] = win.layout
            rows.setdefault(tid, []).extend(_rows(body, win, cam, indices))
    tracks = {}
    for tid, r in sorted(rows.items()):
        arr = vout.track_arrays(tid, r, body.joint_names, body.shape_names, layouts[tid], fps, cam)
        vout.write_track(out, arr)
        tracks[tid] = arr
    return tracks


def track_curves(arr: dict, min_conf: float = 0.3) -> dict[str, np.ndarray]:
    """Per frame of a track: ``frame_index``, ``err2d`` (median px between the detections and the
    fit's reprojection over keypoints with confidence >= ``min_conf``; NaN where none) and
    ``jitter`` (mean 3D acceleration of the COCO-17 keypoints, mm/frame^2, over consecutive
    frames; NaN at the ends and across gaps)."""
    fi = np.asarray(arr["frame_index"])
    d = np.linalg.norm(arr["keypoints2d_fit"] - arr["keypoints2d"], axis=-1)
    used = (arr["keypoints2d_conf"] >= min_conf) & np.asarray(arr["detected"])[:, None]
    err = np.array([np.median(r[u]) if u.any() else np.nan for r, u in zip(d, used)])
    jit = np.full(len(fi), np.nan)
    x = np.asarray(arr["keypoints3d_coco17"], np.float64)
    for i in range(1, len(fi) - 1):
        if fi[i] - fi[i - 1] == fi[i + 1] - fi[i] > 0:
            jit[i] = float(np.linalg.norm(x[i + 1] - 2 * x[i] + x[i - 1], axis=-1).mean() * 1000)
    return {"frame_index": fi, "err2d": err, "jitter": jit}


def write_summary_png(path: Path, tracks: dict[int, dict], n_frames: int, first: int, last: int) -> Path:
    """``summary.png``: per track its frames (a timeline), its 2D error and its jitter over the video.

    Args:
        tracks: ``{track_id: track arrays}``.
        n_frames: frames processed; ``first`` / ``last``: the first and last frame index.
    """
    import cv2

    from smplify.io.outputs import write_png
    from smplify.render.colors import person_color, to_bgr255

    W, left, row = 1200, 110, 26
    curves = {tid: track_curves(a) for tid, a in tracks.items()}
    h_tl = 40 + row * max(len(tracks), 1)
    panels = [("tracks (frames with a detection)", h_tl), ("2D error, median px", 200), ("jitter, mm/frame^2", 200)]
    img = np.full((sum(h for _, h in panels) + 40 * len(panels) + 30, W, 3), 255, np.uint8)
    span = max(last - first, 1)
    xof = lambda f: int(left + (W - left - 20) * (f - first) / span)  # noqa: E731
    y0 = 10
    for k, (title, h) in enumerate(panels):
        cv2.putText(img, title, (10, y0 + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        top, bottom = y0 + 35, y0 + 35 + h
        cv2.rectangle(img, (left, top), (W - 20, bottom), (200, 200, 200), 1)
        if k == 0:
            for i, (tid, c) in enumerate(sorted(curves.items())):
                y = top + 20 + i * row
                col = to_bgr255(person_color(tid))
                cv2.putText(img, f"id {tid}", (20, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.5, col, 1, cv2.LINE_AA)
                for f, det in zip(c["frame_index"], tracks[tid]["detected"]):
                    cv2.line(img, (xof(f), y - 8), (xof(f), y + 8), col if det else (190, 190, 190), 2)
        else:
            key = "err2d" if k == 1 else "jitter"
            vals = np.concatenate([c[key] for c in curves.values()]) if curves else np.array([])
            vals = vals[np.isfinite(vals)]
            vmax = float(np.percentile(vals, 98)) * 1.1 if len(vals) else 1.0
            vmax = max(vmax, 1e-6)
            cv2.putText(img, f"{vmax:.1f}", (40, top + 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (80, 80, 80), 1)
            cv2.putText(img, "0", (90, bottom), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (80, 80, 80), 1)
            for tid, c in sorted(curves.items()):
                pts = [(xof(f), int(bottom - h * min(v, vmax) / vmax)) for f, v in zip(c["frame_index"], c[key])
                       if np.isfinite(v)]
                if len(pts) > 1:
                    cv2.polylines(img, [np.array(pts, np.int32)], False, to_bgr255(person_color(tid)), 2, cv2.LINE_AA)
        y0 = bottom + 5
    cv2.putText(img, f"frame {first}", (left, y0 + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"frame {last} ({n_frames} processed)", (W - 260, y0 + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                (0, 0, 0), 1, cv2.LINE_AA)
    return write_png(path, img)
