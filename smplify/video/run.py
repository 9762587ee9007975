"""``fit_video``: a video (or frame folder / glob / list) -> tracked, sequence-fitted bodies on disk.

Pipeline, three threads on a multi-core CPU: a :class:`~smplify.video.inputs.Prefetcher` decodes
and detects ahead; the run's thread ranks and tracks the people of each window of ``window``
processed frames and fits every track (:mod:`smplify.video.window`); an
:class:`~smplify.video.overlay.OverlayWriter` draws and encodes ``overlay.mp4`` from the finished
windows meanwhile. After each window the per-frame ``result.json`` files and then its
:class:`~smplify.video.checkpoint.WindowCheckpoint` are written atomically: a run that is stopped
(Ctrl-C, a crash, a kill) keeps every finished window, and a second run with the same output
folder continues from them with the same tracker and track states, so its output equals an
uninterrupted run's (an overlay already complete is kept, not drawn again). A frame that fails to
decode, detect or fit is listed in ``errors.json`` and the run goes on. At the end it writes
``track_<id>.npz``, ``summary.json`` and ``summary.png`` (see :mod:`smplify.video.outputs` and
:mod:`smplify.video.finish`).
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

from smplify.errors import ConfigError
from smplify.util.atomic import ensure_output_dir
from smplify.video import outputs as vout
from smplify.video.checkpoint import WindowCheckpoint, checkpoint_path
from smplify.video.inputs import FrameSource, Prefetcher

__all__ = ["fit_video", "RUN_VERSION"]

RUN_VERSION = 2


@dataclasses.dataclass
class _Clock:
    """This run's own work: frames fitted, seconds and CPU seconds of the fitting."""

    frames: int = 0
    seconds: float = 0.0
    cpu: float = 0.0
    start: float = dataclasses.field(default_factory=time.perf_counter)


def fit_video(source, out_dir, *, detector=None, model="anny", every: int = 1, start: int = 0,
              end: int | None = None, window: int = 20, camera=None, focal: float | None = None,
              fov: float | None = None, intrinsics: str | None = None, config=None, sequence=None,
              tracker=None, ranking=None, overlay: bool = True, overlay_scale: float = 0.5,
              renderer: str = "software", video_codec: str = "auto", progress: bool = True,
              fps: float = 30.0, detector_options: dict | None = None, detect_every: int = 10) -> dict:
    """Detect, rank, track and fit every person of a video; write the outputs under ``out_dir``.

    Args:
        source: a video file, a folder of frames, a glob pattern or a ``.txt`` list of images.
        out_dir: output folder (created; a folder holding a finished or stopped run of the same
            settings is resumed: finished windows are skipped).
        detector: a detector spec (``"blazepose"``, see ``smplify detectors``) or an object with
            ``detect(image_bgr, image_path=None) -> list[Keypoints2D]``; ``detector_options``:
            keyword options of ``create_detector`` for a spec.
        detect_every: a detector with a tracking mode (BlazePose) runs its person detector on
            every ``detect_every``-th frame and where a track is lost; the other frames find each
            person from the previous frame's landmarks (:mod:`smplify.video.tracked_detection`);
            1 detects every frame whole.
        model: body spec (``"anny"``, ``"smpl:PATH"``, ...) or a body model.
        every, start, end: frame selection (see :class:`~smplify.video.inputs.FrameSource`).
        window: frames per fitting window.
        camera, focal, fov, intrinsics: the video's intrinsics, one of them at most (default: a
            55 degree field of view), shared by every frame.
        config: :class:`~smplify.fitting.config.FitConfig` (priors, data term, the first window's
            single-image fit; its ``threads`` are the fitting's torch threads).
        sequence, tracker, ranking: :class:`~smplify.video.sequence_fit.SequenceConfig` (its
            ``window`` is replaced by ``window``), :class:`~smplify.video.tracking.TrackerConfig`,
            :class:`~smplify.keypoints.ranking.RankingConfig` (people per frame, before tracking).
        overlay, overlay_scale, renderer, video_codec: ``overlay.mp4`` at ``overlay_scale`` x the
            video's size (see :class:`smplify.io.options.OutputOptions`).
        progress: tqdm progress bars on stderr.
        fps: frame rate of image sequences.
    Returns:
        the summary (also ``summary.json``): frames, tracks, errors, ``fit_fps`` (frames fitted
        this run per second of fitting, ``None`` when none were) and ``fps`` (frames processed
        this run per second of the whole run, decoding to the overlay's last frame).
    Raises:
        KeyboardInterrupt: after writing what was finished, when the run is interrupted.
    """
    clock = _Clock()
    _check_overlay_scale(overlay, overlay_scale)
    src = FrameSource(source, every=every, start=start, end=end, fps=fps)
    job, det_name = _job(src, detector, detector_options, model, camera, focal, fov, intrinsics, config, sequence,
                         tracker, ranking, window, detect_every)
    out = ensure_output_dir(out_dir)  # after the inputs and settings are checked: no empty folder for a bad video
    _check_settings(out, _fingerprint(src, job, det_name, tracker))
    n_win = (len(src) + job.sequence.window - 1) // job.sequence.window
    done, states, errors = _resume(out, n_win, job)
    keep_overlay = overlay and done == n_win and _overlay_complete(out, len(src))
    ovl = _overlay(out, src, job, overlay_scale, renderer, video_codec) if overlay and not keep_overlay else None
    try:
        _feed_finished(ovl, out, src, done, job)
        errors = _fit_windows(out, src, job, det_name, done, n_win, states, errors, ovl, clock, progress)
        if ovl is not None:
            _close_overlay(ovl, src, progress)
    except BaseException as e:  # a kill, a full disk: no temporary overlay is left behind
        if ovl is not None:
            ovl.abort()
        if not isinstance(e, KeyboardInterrupt):
            raise
        vout.write_json(out / "errors.json", errors)
        print(f"smplify: interrupted after {clock.frames} frames of this run; rerun the same command to continue",
              file=sys.stderr)
        raise
    return _summarise(out, src, job, n_win, errors, clock, done, "kept" if keep_overlay else
                      ("written" if overlay else "off"), progress)


def _check_overlay_scale(overlay: bool, scale: float) -> None:
    if overlay and not (math.isfinite(float(scale)) and 0 < float(scale) <= 4):
        raise ConfigError(f"--overlay-scale {scale} must be in (0, 4] (size of overlay.mp4 relative to "
                          "the video), e.g. 0.5")


def _job(src, detector, detector_options, model, camera, focal, fov, intrinsics, config, sequence, tracker,
         ranking, window, detect_every: int = 1):
    """The run's :class:`~smplify.video.window.WindowJob` and the detector (name) it reads frames with."""
    from smplify.body.registry import load_body_model
    from smplify.camera import resolve_camera
    from smplify.fitting.config import FitConfig
    from smplify.fitting.terms import build_priors
    from smplify.keypoints.ranking import RankingConfig
    from smplify.video.sequence_fit import SequenceConfig
    from smplify.video.tracking import Tracker, TrackerConfig
    from smplify.video.window import WindowJob

    cam, cam_source = resolve_camera(src.width, src.height, camera=camera, focal=focal, fov=fov,
                                     intrinsics=intrinsics, image=None)
    cfg = config or FitConfig()
    seq = dataclasses.replace(sequence or SequenceConfig(), window=int(window))
    det, det_name = _detector(detector, detector_options, detect_every)
    body = load_body_model(model) if isinstance(model, str) else model
    spec = model if isinstance(model, str) else getattr(model, "name", "custom")
    job = WindowJob(body, spec, cam, cam_source, cfg, seq, build_priors(body, cfg.priors), ranking or RankingConfig(),
                    Tracker(tracker or TrackerConfig()), det)
    return job, det_name


def _detector(detector, options: dict | None, detect_every: int = 1):
    from smplify.video.tracked_detection import TrackedDetector, supports_tracking

    if int(detect_every) < 1:
        raise ConfigError(f"--detect-every {detect_every} must be >= 1 (1: the person detector on every frame)")
    if detector is None or isinstance(detector, str):
        from smplify.photos.detect import detector_beside_fitting

        det, name = detector_beside_fitting(detector or "blazepose", options), str(detector or "blazepose")
    else:
        det, name = detector, getattr(detector, "name", type(detector).__name__)
    if int(detect_every) > 1 and supports_tracking(det):
        det = TrackedDetector(det, every=int(detect_every))
        name += f", person detector every {int(detect_every)} frames"  # in the resume fingerprint
    return det, name


def _fingerprint(src: FrameSource, job, detector_name: str, tracker) -> dict:
    d = {"version": RUN_VERSION, "source": os.path.abspath(src.source), "every": src.every, "start": src.start,
         "end": src.end, "frames": len(src), "camera": job.camera.to_dict(), "model": job.model_spec,
         "detector": detector_name, "window": job.sequence.window}
    h = hashlib.sha1(repr((job.config, job.sequence, job.tracker.config, job.ranking)).encode()).hexdigest()[:16]
    return d | {"settings_hash": h}


def _check_settings(out: Path, fp: dict) -> None:
    run_json = out / "run.json"
    if run_json.exists():
        old = json.loads(run_json.read_text())
        if old != fp:
            diff = sorted(k for k in set(old) | set(fp) if old.get(k) != fp.get(k))
            raise ConfigError(f"output folder {str(out)!r} holds a run with other settings ({', '.join(diff)}); "
                              "use another --out folder, or delete this one to start again")
    else:
        vout.write_json(run_json, fp)
    from smplify.util.out_paths import inside

    for sub in ("windows", "frames"):  # a symlink planted there must not take the checkpoints elsewhere
        inside(out, out / sub)
    (out / "windows").mkdir(exist_ok=True)


def _resume(out: Path, n_win: int, job) -> tuple[int, dict, list]:
    """How many windows are done, and the track states, errors and tracker state after them."""
    done, states, errors = 0, {}, []
    while done < n_win and (ck := WindowCheckpoint.load(checkpoint_path(out, done))) is not None:
        states, errors = ck.states, ck.errors
        job.tracker.load_state_dict(ck.tracker)
        done += 1
    return done, states, errors


def _overlay_complete(out: Path, n_frames: int) -> bool:
    """An earlier run of these settings finished ``overlay.mp4`` with all its frames."""
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return (out / "overlay.mp4").is_file() and s.get("overlay_frames") == n_frames


def _overlay(out: Path, src: FrameSource, job, scale: float, renderer: str, codec: str):
    from smplify.video.overlay import OverlayWriter

    return OverlayWriter(out / "overlay.mp4", src.fps / src.every, job.body, job.camera, scale=scale,
                         renderer=renderer, codec=codec)


def _feed_finished(ovl, out: Path, src: FrameSource, done: int, job) -> None:
    """The overlay frames of the windows an earlier run finished (decoded again)."""
    if ovl is None or done == 0:
        return
    from smplify.video.finish import frame_params

    drawn: dict = {}
    for w in range(done):
        drawn |= frame_params(WindowCheckpoint.load(checkpoint_path(out, w)), src.indices)
    limit = src.indices[min(done * job.sequence.window, len(src)) - 1]
    for fr in src.frames():
        if fr.index > limit:
            break
        ovl.add(fr.index, fr.image, drawn.get(fr.index, []))


def _fit_windows(out, src, job, det_name, done, n_win, states, errors, ovl, clock, progress) -> list:
    """Fit the windows from ``done`` on; returns the run's errors."""
    from smplify.util.threads import torch_threads
    from smplify.video.finish import frame_params
    from smplify.video.window import fit_window, write_window_frames

    if done >= n_win:
        return errors
    W = job.sequence.window
    steps = src.indices
    bar = _bar(len(steps), done * W, src.name, progress)
    prefetch = Prefetcher(src.frames(skip_before=steps[done * W]), job.detector, depth=2 * W,
                          reset_at=frozenset(steps[::W]))
    try:
        it = iter(prefetch)
        with torch_threads(job.config.threads):
            for w in range(done, n_win):
                w_steps = list(range(w * W, min((w + 1) * W, len(steps))))
                frames = [next(it) for _ in w_steps]
                t0, c0 = time.perf_counter(), time.thread_time()
                ckpt, skipped = fit_window(job, frames, w_steps, states, errors)
                write_window_frames(out, job, frames, w_steps, ckpt, skipped)
                ckpt.save(checkpoint_path(out, w))
                vout.write_json(out / "errors.json", ckpt.errors)
                states, errors = ckpt.states, ckpt.errors
                clock.seconds += time.perf_counter() - t0
                clock.cpu += time.thread_time() - c0
                clock.frames += len(w_steps)
                bar.update(len(w_steps))
                if ovl is not None:
                    drawn = frame_params(ckpt, steps)
                    for fr in frames:
                        ovl.add(fr.index, fr.image, drawn.get(fr.index, []))
    finally:
        prefetch.close()
        bar.close()
    return errors


def _close_overlay(ovl, src: FrameSource, progress: bool) -> None:
    """Wait for the overlay's last frames (a progress bar for the ones still to draw)."""
    bar = _bar(len(src), ovl.frames, f"{src.name} overlay", progress)
    ovl.progress = bar.update
    try:
        ovl.close()
    finally:
        bar.close()


def _summarise(out: Path, src: FrameSource, job, n_win: int, errors: list, clock: _Clock, done_before: int,
               overlay_state: str, progress: bool) -> dict:
    from smplify.video.finish import load_windows, write_summary_png, write_tracks

    wins = load_windows(out, n_win)
    tracks = write_tracks(out, wins, job.body, job.camera, src.indices, src.fps / src.every)
    indices = list(src.indices)
    if tracks:
        write_summary_png(out / "summary.png", tracks, len(src), indices[0], indices[-1])
    seconds = time.perf_counter() - clock.start
    summary = {
        "source": src.source, "frames": len(src),
        "people_detections": sum(len(p) for ck in wins for p in ck.people if p),
        "tracks": {str(t): {"frames": int(a["detected"].sum()), "first_frame": int(a["frame_index"][0]),
                            "last_frame": int(a["frame_index"][-1])} for t, a in tracks.items()},
        "errors": len(errors), "error_frames": sorted({e["frame"] for e in errors}), "windows": n_win,
        "windows_resumed": done_before, "fitted_frames_this_run": clock.frames,
        "fit_seconds": round(clock.seconds, 3), "fit_cpu_seconds": round(clock.cpu, 3),
        "fit_fps": round(clock.frames / clock.seconds, 3) if clock.frames else None,
        "fit_fps_cpu": round(clock.frames / clock.cpu, 3) if clock.frames and clock.cpu > 0 else None,
        "overlay": overlay_state, "overlay_frames": len(src) if overlay_state in ("kept", "written") else 0,
        "seconds": round(seconds, 3), "fps": round(clock.frames / seconds, 3) if clock.frames else None,
    }
    vout.write_json(out / "summary.json", summary)
    if progress:
        print(_summary_line(summary, out), file=sys.stderr)
    return summary


def _summary_line(s: dict, out: Path) -> str:
    head = f"{s['source']}: {s['frames']} frames, {len(s['tracks'])} tracks, {s['errors']} errors"
    if not s["fitted_frames_this_run"]:
        kept = "; the overlay was complete and kept" if s["overlay"] == "kept" else ""
        return f"{head}; all {s['windows']} windows were finished by an earlier run{kept} -> {out}"
    resumed = f" ({s['windows_resumed']} windows resumed)" if s["windows_resumed"] else ""
    return (f"{head}; this run fitted {s['fitted_frames_this_run']} frames{resumed} at {s['fit_fps']} frames/s, "
            f"{s['fps']} frames/s end to end -> {out}")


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
