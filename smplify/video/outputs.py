"""Files of a video run: per-frame ``result.json``, per-track ``track_<id>.npz``, ``overlay.mp4``,
``errors.json``. Every file is written atomically (temp file + ``os.replace``).

Layout of the output folder ``OUT``::

    OUT/run.json                      settings of the run (a resumed run must match them)
    OUT/windows/window_<w>.npz        checkpoint of window w (fits, detections, tracker state)
    OUT/frames/<frame>/result.json    per frame, the single-image schema (smplify.fitting.result),
                                      with "frame_index" and every person's "track_id"
    OUT/track_<id>.npz                per track: see :func:`track_arrays`
    OUT/overlay.mp4                   the fitted bodies over the video, coloured by track id
                                      (smplify.video.overlay)
    OUT/errors.json                   frames that failed to decode, detect or fit
    OUT/summary.json                  counts, timings, throughput
    OUT/summary.png                   a timeline of the tracks, their 2D error and jitter per frame
                                      (smplify.video.finish)

Coordinates: OpenCV camera frame (x right, y down, z forward), metres; pixels for 2D.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from smplify.camera import Camera, project_points
from smplify.fitting.quality import assess_fit
from smplify.fitting.result import FitQuality, FitResult, PersonFit
from smplify.util.atomic import atomic_save_npz, atomic_write_text
from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["frame_people", "frame_result", "write_json", "write_frame_result", "track_arrays", "write_track",
           "frame_dir"]


def write_json(path: Path, obj) -> Path:
    """``obj`` as indented JSON at ``path``, atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=1, allow_nan=False))


def frame_dir(out_dir: Path, frame_index: int) -> Path:
    return Path(out_dir) / "frames" / f"{frame_index:06d}"


def frame_people(body, win, in_layout: str, camera: Camera) -> dict[int, dict]:
    """Per window frame index ``t`` (detected frames only) the arrays a :class:`PersonFit` needs
    (``quality.energy`` is the window's final objective divided by its frames).

    Args:
        body: the body model.
        win: a :class:`~smplify.video.sequence_fit.WindowFit`.
        in_layout: the detections' layout (the layout of ``keypoints3d`` / ``keypoints2d_fit``).
        camera: the video's intrinsics.
    """
    from smplify.video.sequence_fit import keypoints_in_layout

    p = win.params
    xyz_in, valid_in = keypoints_in_layout(body, p, win.layout, in_layout)
    xyz_c, _ = keypoints_in_layout(body, p, win.layout, "coco17")
    xyz_fl, _ = keypoints_in_layout(body, p, win.layout, win.layout)
    K = camera.K_tensor()
    M = len(win.steps)
    with torch.no_grad():
        fit2d_in = project_points(torch.as_tensor(xyz_in), K.expand(M, 3, 3)).numpy()
        fit2d_fl = project_points(torch.as_tensor(xyz_fl), K.expand(M, 3, 3)).numpy()
    out = {}
    names = get_layout(win.layout).joints
    for t in range(M):
        if not win.detected[t]:
            continue
        used = win.conf[t] > 0
        vis = win.target[t][used]
        h = float(np.ptp(vis[:, 1])) if len(vis) >= 2 else 100.0
        q = assess_fit(win.energy / M, fit2d_fl[t], win.target[t], used, names, max(h, 20.0),
                       (camera.width, camera.height), float(p["transl"][t, 2]), ())
        out[t] = dict(pose=p["pose"][t], shape=p["shape"][t], global_orient=p["global_orient"][t],
                      transl=p["transl"][t], keypoints3d=xyz_in[t].astype(np.float32),
                      keypoints3d_valid=valid_in, keypoints3d_coco17=xyz_c[t].astype(np.float32),
                      keypoints2d_fit=fit2d_in[t].astype(np.float32), quality=q)
    return out


def frame_result(body, model_spec: str, camera: Camera, frame_index: int, image_path: str | None,
                 people: list[Keypoints2D], fits: dict[int, dict | str], layout: str,
                 camera_source: str | None) -> FitResult:
    """The :class:`FitResult` of one frame: ``people`` in detector order, ``fits[track_id]`` the
    arrays of :func:`frame_people` or a string saying why that track was not fitted."""
    out = []
    for kp in people:
        f = fits.get(kp.track_id, "not fitted")
        if isinstance(f, str):
            q = FitQuality(float("nan"), float("nan"), float("nan"), 0, (), (f,))
            out.append(PersonFit(False, kp, q, track_id=kp.track_id))
        else:
            out.append(PersonFit(True, kp, f["quality"], pose=f["pose"], shape=f["shape"],
                                 global_orient=f["global_orient"], transl=f["transl"],
                                 keypoints3d=f["keypoints3d"], keypoints3d_valid=f["keypoints3d_valid"],
                                 keypoints3d_coco17=f["keypoints3d_coco17"],
                                 keypoints2d_fit=f["keypoints2d_fit"], track_id=kp.track_id))
    return FitResult(camera, model_spec, tuple(body.joint_names), tuple(body.shape_names), layout,
                     tuple(out), image_path, int(frame_index), {}, camera_source)


def write_frame_result(out_dir: Path, result: FitResult) -> Path:
    """``OUT/frames/<frame>/result.json`` (atomic)."""
    d = frame_dir(out_dir, result.frame_index)
    d.mkdir(parents=True, exist_ok=True)
    return write_json(d / "result.json", result.to_dict())


def track_arrays(track_id: int, rows: list[dict], joint_names, shape_names, fit_layout: str, fps: float,
                 camera: Camera) -> dict:
    """The arrays of ``track_<id>.npz`` from the track's per-frame rows (sorted by frame).

    Keys: ``track_id``, ``frame_index (T,)``, ``detected (T,)`` bool (False: in-filled by the
    smoothness term), ``pose (T, J-1, 3)`` axis-angle rad, ``global_orient (T, 3)``,
    ``transl (T, 3)`` m, ``shape (S,)`` (the track's frozen shape), ``shape_per_frame (T, S)``
    (equal to ``shape`` except in the windows before it froze, see ``SequenceConfig.shape_frames``), ``keypoints3d (T, K, 3)`` m and
    ``keypoints2d_fit (T, K, 2)`` px in ``layout``, ``keypoints3d_coco17 (T, 17, 3)`` m,
    ``keypoints2d (T, K, 2)`` / ``keypoints2d_conf (T, K)`` the detections in ``layout``
    (conf 0 where missed), ``joint_names``, ``shape_names``, ``joints`` (of ``layout``), ``layout``,
    ``fps`` (of the processed frames), ``K`` ``(3, 3)`` intrinsics.
    """
    rows = sorted(rows, key=lambda r: r["frame_index"])
    st = lambda k: np.stack([r[k] for r in rows]).astype(np.float32)  # noqa: E731
    return {
        "track_id": np.asarray(track_id), "frame_index": np.array([r["frame_index"] for r in rows], np.int64),
        "detected": np.array([r["detected"] for r in rows], bool),
        "pose": st("pose"), "global_orient": st("global_orient"), "transl": st("transl"),
        "shape": np.asarray(rows[-1]["shape"], np.float32), "shape_per_frame": st("shape"),
        "keypoints3d": st("keypoints3d"), "keypoints2d_fit": st("keypoints2d_fit"),
        "keypoints3d_coco17": st("keypoints3d_coco17"), "keypoints2d": st("target"),
        "keypoints2d_conf": st("conf"), "joint_names": np.array(joint_names), "shape_names": np.array(shape_names),
        "joints": np.array(get_layout(fit_layout).joints), "layout": np.asarray(fit_layout),
        "fps": np.asarray(float(fps)), "K": camera.K().astype(np.float32),
    }


def write_track(out_dir: Path, arrays: dict) -> Path:
    return atomic_save_npz(Path(out_dir) / f"track_{int(arrays['track_id'])}.npz", arrays)
