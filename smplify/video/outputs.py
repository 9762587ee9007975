"""Files of a video run: per-frame ``result.json``, per-track ``track_<id>.npz``, ``overlay.mp4``,
``errors.json``. Every file is written atomically (temp file + ``os.replace``).

Layout of the output folder ``OUT``::

    OUT/run.json                      settings of the run (a resumed run must match them)
    OUT/windows/window_<w>.npz        checkpoint of window w (fits, detections, tracker state)
    OUT/frames/<frame>/result.json    per frame, the single-image schema (smplify.fitting.result),
                                      with "frame_index" and every person's "track_id"
    OUT/track_<id>.npz                per track: see :func:`track_arrays`
    OUT/overlay.mp4                   the fitted bodies over the video, coloured by track id
    OUT/errors.json                   frames that failed to decode, detect or fit
    OUT/summary.json                  counts, timings, throughput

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

__all__ = ["frame_people", "frame_result", "write_json", "write_frame_result", "track_arrays",
           "write_overlay", "frame_dir"]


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


def write_overlay(path: Path, frames, fps: float, body, per_frame: dict[int, list[tuple[int, dict]]],
                  camera: Camera, *, scale: float = 0.5, alpha: float = 0.7, renderer: str = "auto",
                  codec: str = "auto", progress=None) -> Path:
    """``overlay.mp4``: every frame with its fitted bodies (coloured by track id, labelled).

    Args:
        path: the video file to write.
        frames: iterator of :class:`~smplify.video.inputs.Frame` (decoded again from the source).
        fps: frame rate of the output.
        body: the body model (meshes).
        per_frame: frame index -> ``[(track_id, {"pose", "shape", "global_orient", "transl"}), ...]``.
        camera: the video's intrinsics.
        scale: output resolution relative to the video.
        alpha, renderer: see :class:`smplify.io.options.OutputOptions`.
        codec: ``auto`` (avc1, then vp09, then mp4v) or a fourcc.
        progress: callable ``progress(n)`` after each frame, or ``None``.
    """
    import cv2

    from smplify.io.options import OutputOptions
    from smplify.io.video_writer import VideoWriter
    from smplify.render.colors import person_color, to_bgr255
    from smplify.render.renderer import get_renderer
    from smplify.render.scene import SceneMesh
    from smplify.render.views import render_overlay

    opts = OutputOptions(alpha=alpha, scale=scale, renderer=renderer, max_side=0)  # labels assume `scale`
    r = get_renderer(renderer)
    W, H = int(round(camera.width * scale)), int(round(camera.height * scale))
    W, H = W - W % 2, H - H % 2
    faces = body.faces.cpu().numpy()
    cam_s = camera.scaled(scale)
    # smplify.io.VideoWriter: codec probing without FFmpeg noise, temp file + rename on success.
    with VideoWriter(path, fps, (W, H), codec=codec) as writer:
        for fr in frames:
            if fr.image is None:
                img = np.zeros((H, W, 3), np.uint8)
                cv2.putText(img, f"frame {fr.index}: unreadable", (10, 30), cv2.FONT_HERSHEY_SIMPLEX,
                            0.8, (0, 0, 255), 2, cv2.LINE_AA)
            else:
                people = per_frame.get(fr.index, [])
                meshes, labels = [], []
                if people:
                    tp = {k: torch.as_tensor(np.stack([p[k] for _, p in people])) for k in
                          ("pose", "shape", "global_orient", "transl")}
                    with torch.no_grad():
                        verts = body(**tp, vertices=True).vertices.numpy()
                    for (tid, p), v in zip(people, verts):
                        meshes.append(SceneMesh(v, faces, person_color(tid)))
                        labels.append((tid, v))
                img = render_overlay(fr.image, meshes, camera, opts, renderer=r)
                for tid, v in labels:
                    top = v[np.argmin(v[:, 1])]
                    u = cam_s.fx * top[0] / top[2] + cam_s.cx
                    vv = cam_s.fy * top[1] / top[2] + cam_s.cy
                    org = (int(u) - 20, max(int(vv) - 12, 24))
                    txt = f"id {tid}"
                    cv2.putText(img, txt, org, cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 0, 0), 5, cv2.LINE_AA)
                    cv2.putText(img, txt, org, cv2.FONT_HERSHEY_SIMPLEX, 0.9, to_bgr255(person_color(tid)),
                                2, cv2.LINE_AA)
                cv2.putText(img, f"{fr.index}", (8, H - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                            (255, 255, 255), 2, cv2.LINE_AA)
            if img.shape[:2] != (H, W):
                img = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)
            writer.write(img)
            if progress is not None:
                progress(1)
    return Path(path)
