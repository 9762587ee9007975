"""``fit_video``: a video (or frame folder / glob / list) -> tracked, sequence-fitted bodies on disk.

Pipeline: :class:`~smplify.video.inputs.FrameSource` decodes, a
:class:`~smplify.video.inputs.Prefetcher` thread detects ahead of the fitting,
:class:`~smplify.video.tracking.Tracker` links people, and every window of ``window`` processed
frames is fitted per track (:func:`~smplify.video.sequence_fit.fit_track_window`). After each
window the per-frame ``result.json`` files and then the window's checkpoint
(``windows/window_<w>.npz``) are written atomically: a run that is stopped (Ctrl-C, a crash, a
kill) keeps every finished window, and a second run with the same output folder skips them and
continues with the same tracker and track states, so its output equals an uninterrupted run.
A frame that fails to decode, detect or fit is listed in ``errors.json`` and the run goes on.
At the end it writes ``track_<id>.npz``, ``overlay.mp4`` and ``summary.json``
(see :mod:`smplify.video.outputs`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from smplify.camera import Camera, project_points, resolve_camera
from smplify.errors import ConfigError
from smplify.fitting.config import FitConfig
from smplify.util.atomic import atomic_save_npz, ensure_output_dir
from smplify.keypoints import Keypoints2D
from smplify.keypoints.ranking import RankingConfig, rank_people
from smplify.video import outputs as vout
from smplify.video.inputs import FrameSource, Prefetcher
from smplify.video.sequence_fit import SequenceConfig, TrackState, WindowFit, fit_track_window, keypoints_in_layout
from smplify.video.tracking import Tracker, TrackerConfig

__all__ = ["fit_video", "RUN_VERSION"]

RUN_VERSION = 1


def _people_to_json(people: list[Keypoints2D]) -> list[dict]:
    return [p.to_dict() | {"xy_exact": np.asarray(p.xy, np.float32).tolist(),
                           "conf_exact": np.asarray(p.conf, np.float32).tolist()} for p in people]


def _people_from_json(rows: list[dict]) -> list[Keypoints2D]:
    return [Keypoints2D(r["layout"], np.array(r["xy_exact"], np.float32), np.array(r["conf_exact"], np.float32),
                        None if r.get("bbox") is None else np.array(r["bbox"], np.float32), r.get("track_id"),
                        r.get("score")) for r in rows]


def _fingerprint(src: FrameSource, camera: Camera, model: str, cfg: FitConfig, seq: SequenceConfig,
                 tcfg: TrackerConfig, detector_name: str) -> dict:
    d = {"version": RUN_VERSION, "source": os.path.abspath(src.source), "every": src.every, "start": src.start,
         "end": src.end, "frames": len(src), "camera": camera.to_dict(), "model": model, "detector": detector_name,
         "window": seq.window}
    h = hashlib.sha1(repr((cfg, seq, tcfg)).encode()).hexdigest()[:16]
    return d | {"settings_hash": h}


def _detector(detector, options: dict | None):
    if detector is None or isinstance(detector, str):
        from smplify.detectors.registry import create_detector

        det = create_detector(detector or "blazepose", **(options or {}))
        return det, str(detector or "blazepose")
    return detector, getattr(detector, "name", type(detector).__name__)


def _load_window(path: Path) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception:  # noqa: BLE001 - a damaged checkpoint is redone
        return None


def fit_video(source, out_dir, *, detector=None, model="anny", every: int = 1, start: int = 0,
              end: int | None = None, window: int = 20, camera: Camera | None = None,
              focal: float | None = None, fov: float | None = None, intrinsics: str | None = None,
              config: FitConfig | None = None, sequence: SequenceConfig | None = None,
              tracker: TrackerConfig | None = None, overlay: bool = True, overlay_scale: float = 0.5,
              renderer: str = "auto", video_codec: str = "auto", progress: bool = True,
              fps: float = 30.0, threads: int = 1, detector_options: dict | None = None,
              ranking=None) -> dict:
    """Detect, track and fit every person of a video; write the outputs under ``out_dir``.

    Args:
        source: a video file, a folder of frames, a glob pattern or a ``.txt`` list of images.
        out_dir: output folder (created; a folder holding a finished or stopped run of the same
            settings is resumed: finished windows are skipped).
        detector: a detector spec (``"blazepose"``, see ``smplify detectors``) or an object with
            ``detect(image_bgr, image_path=None) -> list[Keypoints2D]``.
        model: body spec (``"anny"``, ``"smpl:PATH"``, ...).
        every, start, end: frame selection (see :class:`~smplify.video.inputs.FrameSource`).
        window: frames per fitting window.
        camera, focal, fov, intrinsics: the video's intrinsics, one of them at most (default: a
            55 degree field of view), shared by every frame.
        config: fitter settings (priors, data term; the first window's single-image fit).
        sequence: sequence settings (its ``window`` is replaced by ``window``).
        tracker: tracker settings.
        overlay: write ``overlay.mp4`` (``overlay_scale`` x the video's size).
        renderer, video_codec: see :class:`smplify.io.options.OutputOptions`.
        progress: tqdm progress bars on stderr.
        fps: frame rate of image sequences.
        threads: torch CPU threads for the fitting (decoding and detection run beside it).
        detector_options: keyword options of ``create_detector`` for a detector spec
            (e.g. ``{"max_people": 2}``).
    Returns:
        the summary dict (also written to ``summary.json``): frames, tracks, errors, timings,
        ``fit_fps`` (fitted frames per second of fitting) and ``fps`` (end to end).
    Raises:
        KeyboardInterrupt: after writing what was finished, when the run is interrupted.
    """
    t_start = time.perf_counter()
    if overlay and not (math.isfinite(float(overlay_scale)) and 0 < float(overlay_scale) <= 4):
        raise ConfigError(f"--overlay-scale {overlay_scale} must be in (0, 4] (size of overlay.mp4 relative to "
                          "the video), e.g. 0.5")
    src = FrameSource(source, every=every, start=start, end=end, fps=fps)
    cam, cam_source = resolve_camera(src.width, src.height, camera=camera, focal=focal, fov=fov,
                                     intrinsics=intrinsics, image=None)
    cfg = config or FitConfig()
    seq = dataclasses.replace(sequence or SequenceConfig(), window=int(window))
    tcfg = tracker or TrackerConfig()
    rank_cfg = ranking or RankingConfig()
    det, det_name = _detector(detector, detector_options)
    from smplify.body.registry import load_body_model

    body = load_body_model(model) if isinstance(model, str) else model
    model_spec = model if isinstance(model, str) else getattr(model, "name", "custom")
    out = ensure_output_dir(out_dir)  # after the inputs and settings are checked: no empty folder for a bad video
    fp = _fingerprint(src, cam, model_spec, cfg, seq, tcfg, det_name)
    run_json = out / "run.json"
    if run_json.exists():
        old = json.loads(run_json.read_text())
        if old != fp:
            diff = sorted(k for k in set(old) | set(fp) if old.get(k) != fp.get(k))
            raise ConfigError(f"output folder {str(out)!r} holds a run with other settings ({', '.join(diff)}); "
                              "use another --out folder, or delete this one to start again")
    else:
        vout.write_json(run_json, fp)
    (out / "windows").mkdir(exist_ok=True)
    steps = src.indices
    n_win = (len(steps) + seq.window - 1) // seq.window
    old_threads = torch.get_num_threads()
    if threads > 0:
        torch.set_num_threads(threads)
    from smplify.fitting.terms import build_priors

    priors = build_priors(body, cfg.priors)
    tracker_obj = Tracker(tcfg)
    states: dict[int, TrackState] = {}
    errors: list[dict] = []
    done = 0
    # resume: every finished window in order
    while done < n_win:
        z = _load_window(out / "windows" / f"window_{done:05d}.npz")
        if z is None:
            break
        errors = json.loads(str(z["errors"]))
        tracker_obj.load_state_dict(json.loads(str(z["tracker"])))
        states = {int(t): TrackState.from_arrays(z, f"s{t}_") for t in json.loads(str(z["state_ids"]))}
        done += 1
    bar = _bar(len(steps), done * seq.window, src.name, progress)
    t_fit = cpu_fit = 0.0
    n_fit_frames = 0
    interrupted = False
    prefetch = None
    try:
        if done < n_win:
            prefetch = Prefetcher(src.frames(skip_before=steps[done * seq.window]), det, depth=2 * seq.window)
            it = iter(prefetch)
            for w in range(done, n_win):
                w_steps = list(range(w * seq.window, min((w + 1) * seq.window, len(steps))))
                frames = [next(it) for _ in w_steps]
                t0, c0 = time.perf_counter(), time.thread_time()
                win_errors, people_by_frame = [], []
                for s, fr in zip(w_steps, frames):
                    if fr.error is not None:
                        stage = "detect" if fr.image is not None else "decode"
                        win_errors.append({"frame": fr.index, "stage": stage, "message": fr.error})
                        people_by_frame.append(None)
                    else:
                        ranked = rank_people(list(fr.people or []), src.width, src.height, rank_cfg).people
                        people_by_frame.append(tracker_obj.update(ranked, s))
                fits, new_states, fit_errors, skipped = _fit_window(body, people_by_frame, w_steps, frames, cam,
                                                                    cfg, seq, states, priors)
                win_errors += fit_errors
                states.update(new_states)
                _write_window_frames(out, body, model_spec, cam, cam_source, frames, w_steps, people_by_frame, fits,
                                     skipped)
                errors = errors + win_errors
                arrays = {"errors": np.asarray(json.dumps(errors)),
                          "tracker": np.asarray(json.dumps(tracker_obj.state_dict())),
                          "state_ids": np.asarray(json.dumps(sorted(states))),
                          "frames": np.array([fr.index for fr in frames], np.int64),
                          "people": np.asarray(json.dumps([None if p is None else _people_to_json(p)
                                                           for p in people_by_frame]))}
                for tid, st in states.items():
                    arrays |= st.to_arrays(f"s{tid}_")
                for tid, (win, _) in fits.items():
                    arrays |= {f"w{tid}_{k}": v for k, v in win.params.items()}
                    arrays |= {f"w{tid}_steps": win.steps, f"w{tid}_detected": win.detected,
                               f"w{tid}_target": win.target, f"w{tid}_conf": win.conf,
                               f"w{tid}_layout": np.asarray(win.layout), f"w{tid}_energy": np.asarray(win.energy),
                               f"w{tid}_in_layout": np.asarray(_in_layout(people_by_frame, tid))}
                arrays["fitted_ids"] = np.asarray(json.dumps(sorted(fits)))
                atomic_save_npz(out / "windows" / f"window_{w:05d}.npz", arrays)
                vout.write_json(out / "errors.json", errors)
                t_fit += time.perf_counter() - t0
                cpu_fit += time.thread_time() - c0
                n_fit_frames += len(w_steps)
                done = w + 1
                bar.update(len(w_steps))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if prefetch is not None:
            prefetch.close()
        bar.close()
        if threads > 0:
            torch.set_num_threads(old_threads)
    if interrupted:
        vout.write_json(out / "errors.json", errors)
        print(f"smplify: interrupted after {done}/{n_win} windows; rerun the same command to continue",
              file=sys.stderr)
        raise KeyboardInterrupt
    summary = _finish(out, src, body, cam, seq, overlay, overlay_scale, renderer, video_codec, progress, errors)
    summary |= {"windows": n_win, "fitted_frames_this_run": n_fit_frames, "fit_seconds": round(t_fit, 3),
                "fit_fps": round(n_fit_frames / t_fit, 3) if t_fit > 0 else None,
                "fit_cpu_seconds": round(cpu_fit, 3),
                "fit_fps_cpu": round(n_fit_frames / cpu_fit, 3) if cpu_fit > 0 else None,
                "seconds": round(time.perf_counter() - t_start, 3)}
    summary["fps"] = round(len(steps) / summary["seconds"], 3)
    vout.write_json(out / "summary.json", summary)
    if progress:
        print(f"{src.source}: {summary['frames']} frames, {len(summary['tracks'])} tracks, "
              f"{len(errors)} errors; fitting {summary['fit_fps']} frames/s, end to end {summary['fps']} frames/s "
              f"-> {out}", file=sys.stderr)
    return summary


def _in_layout(people_by_frame, tid) -> str:
    for ps in people_by_frame:
        for p in ps or []:
            if p.track_id == tid:
                return p.layout
    return ""


def _bar(total: int, initial: int, name: str, enabled: bool):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        enabled = False
    if not enabled:
        class _No:
            def update(self, n): pass
            def close(self): pass
        return _No()
    return tqdm(total=total, initial=initial, desc=f"fit {name}", unit="frame", dynamic_ncols=True,
                file=sys.stderr)


def _fit_window(body, people_by_frame, w_steps, frames, cam, cfg, seq, states, priors):
    """Fit every track present in the window; returns ``{tid: (WindowFit, in_layout)}``, new
    states and fit errors."""
    tids = sorted({p.track_id for ps in people_by_frame if ps for p in ps})
    fits, new_states, errs, skipped = {}, {}, [], {}
    for tid in tids:
        per = []
        for ps in people_by_frame:
            match = [p for p in (ps or []) if p.track_id == tid]
            per.append(match[0] if match else None)
        det = [i for i, p in enumerate(per) if p is not None]
        if tid not in states and len(det) < seq.min_track_frames:
            skipped[tid] = f"not fitted: track too short ({len(det)} frames, need {seq.min_track_frames})"
            continue
        lo, hi = det[0], det[-1] + 1
        t_people, t_steps = per[lo:hi], w_steps[lo:hi]
        st = states.get(tid)
        gap = t_steps[0] - st.last_step - 1 if st is not None else 0
        if 0 < gap <= seq.max_gap:  # in-fill the frames the track was missed in since its last fit
            t_people = [None] * gap + t_people
            t_steps = list(range(st.last_step + 1, t_steps[0])) + t_steps
        try:
            win = fit_track_window(body, t_people, t_steps, cam, cfg, seq, st, priors=priors)
        except Exception as e:  # noqa: BLE001 - one track's failure must not stop the run
            for i in det:
                errs.append({"frame": frames[i].index, "stage": "fit", "track_id": tid,
                             "message": f"{type(e).__name__}: {e}"})
            continue
        if win is None:
            for i in det:
                errs.append({"frame": frames[i].index, "stage": "fit", "track_id": tid,
                             "message": "not enough keypoints to start the track"})
            continue
        fits[tid] = (win, per[det[0]].layout)
        new_states[tid] = win.state
    return fits, new_states, errs, skipped


def _write_window_frames(out, body, model_spec, cam, cam_source, frames, w_steps, people_by_frame, fits,
                                     skipped):
    """Per-frame ``result.json`` of the window's readable frames."""
    per_t = {tid: vout.frame_people(body, win, lay, cam) for tid, (win, lay) in fits.items()}
    for fr, s, ps in zip(frames, w_steps, people_by_frame):
        if ps is None:
            continue
        fmap: dict = {}
        for tid in {p.track_id for p in ps}:
            if tid not in fits:
                fmap[tid] = skipped.get(tid, "not fitted (see errors.json)")
                continue
            t = s - int(fits[tid][0].steps[0])
            fmap[tid] = per_t[tid].get(t, "not fitted")
        layout = ps[0].layout if ps else "coco17"
        res = vout.frame_result(body, model_spec, cam, fr.index, fr.path, ps, fmap, layout, cam_source)
        vout.write_frame_result(out, res)


def _finish(out: Path, src: FrameSource, body, cam: Camera, seq: SequenceConfig, overlay: bool, overlay_scale: float,
            renderer: str, video_codec: str, progress: bool, errors: list) -> dict:
    """``track_<id>.npz`` from every window checkpoint, then ``overlay.mp4``; the summary."""
    n_win = (len(src) + seq.window - 1) // seq.window
    rows: dict[int, list[dict]] = {}
    per_frame: dict[int, list] = {}
    layouts: dict[int, str] = {}
    n_people = 0
    for w in range(n_win):
        z = _load_window(out / "windows" / f"window_{w:05d}.npz")
        if z is None:
            raise ConfigError(f"window checkpoint {w} in {str(out)!r} is missing or damaged; rerun to redo it")
        people = json.loads(str(z["people"]))
        n_people += sum(len(p) for p in people if p)
        for tid in json.loads(str(z["fitted_ids"])):
            pre = f"w{tid}_"
            params = {k: z[pre + k] for k in ("pose", "shape", "global_orient", "transl")}
            win = WindowFit(z[pre + "steps"], z[pre + "detected"], params, str(z[pre + "layout"]), z[pre + "target"],
                            z[pre + "conf"], float(z[pre + "energy"]), None)
            layouts[tid] = win.layout
            xyz_fl, _ = keypoints_in_layout(body, params, win.layout, win.layout)
            xyz_c, _ = keypoints_in_layout(body, params, win.layout, "coco17")
            with torch.no_grad():
                uv = project_points(torch.as_tensor(xyz_fl), cam.K_tensor().expand(len(xyz_fl), 3, 3)).numpy()
            for t, s in enumerate(win.steps):
                fi = int(src.indices[int(s)])
                p_t = {k: params[k][t] for k in params}
                rows.setdefault(tid, []).append(p_t | {"frame_index": fi, "detected": bool(win.detected[t]),
                                                       "keypoints3d": xyz_fl[t], "keypoints2d_fit": uv[t],
                                                       "keypoints3d_coco17": xyz_c[t], "target": win.target[t],
                                                       "conf": win.conf[t]})
                if win.detected[t]:
                    per_frame.setdefault(fi, []).append((tid, p_t))
    tracks = {}
    for tid, r in sorted(rows.items()):
        arr = vout.track_arrays(tid, r, body.joint_names, body.shape_names, layouts[tid], src.fps / src.every, cam)
        vout.write_track(out, arr)
        tracks[str(tid)] = {"frames": int(arr["detected"].sum()), "first_frame": int(arr["frame_index"][0]),
                            "last_frame": int(arr["frame_index"][-1])}
    if overlay:
        bar = _bar(len(src), 0, f"{src.name} overlay", progress)
        try:
            vout.write_overlay(out / "overlay.mp4", src.frames(), src.fps / src.every, body, per_frame, cam,
                               scale=overlay_scale, renderer=renderer, codec=video_codec, progress=bar.update)
        finally:
            bar.close()
    return {"source": src.source, "frames": len(src), "people_detections": n_people, "tracks": tracks,
            "errors": len(errors), "error_frames": sorted({e["frame"] for e in errors})}
