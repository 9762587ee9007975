"""One window of a video run: its frames' people ranked and tracked, each track fitted, each
frame's ``result.json`` written; the outcome is a :class:`~smplify.video.checkpoint.WindowCheckpoint`.
"""

from __future__ import annotations

import dataclasses

from smplify.keypoints.ranking import rank_people
from smplify.video import outputs as vout
from smplify.video.checkpoint import WindowCheckpoint

__all__ = ["WindowJob", "fit_window", "write_window_frames"]


@dataclasses.dataclass
class WindowJob:
    """What every window of a run shares: the body and its spec, the camera (and where it came
    from), the fit / sequence settings, the priors, the ranking of people, the tracker and the
    detector the frames are read with."""

    body: object
    model_spec: str
    camera: object
    camera_source: str | None
    config: object
    sequence: object
    priors: object
    ranking: object
    tracker: object
    detector: object = None


def _track_people(job: WindowJob, frames, w_steps) -> tuple[list, list[dict]]:
    """The window's people per frame (``None``: unreadable), ranked, de-duplicated and tracked."""
    errors, ranked = [], []
    for fr in frames:
        if fr.error is not None:
            errors.append({"frame": fr.index, "stage": "detect" if fr.image is not None else "decode",
                           "message": fr.error})
            ranked.append(None)
        else:
            H, W = fr.image.shape[:2]
            ranked.append(rank_people(list(fr.people or []), W, H, job.ranking).people)
    return job.tracker.track_window(ranked, list(w_steps)), errors


def _fit_track(job: WindowJob, tid: int, people_by_frame, w_steps, frames, states):
    """``(WindowFit | None, error rows, skip reason | None)`` of one track in the window."""
    from smplify.video.sequence_fit import fit_track_window

    seq = job.sequence
    per = [next((p for p in (ps or []) if p.track_id == tid), None) for ps in people_by_frame]
    det = [i for i, p in enumerate(per) if p is not None]
    if tid not in states and len(det) < seq.min_track_frames:
        return None, [], f"not fitted: track too short ({len(det)} frames, need {seq.min_track_frames})"
    lo, hi = det[0], det[-1] + 1
    t_people, t_steps = per[lo:hi], list(w_steps[lo:hi])
    st = states.get(tid)
    gap = t_steps[0] - st.last_step - 1 if st is not None else 0
    if 0 < gap <= seq.max_gap:  # in-fill the frames the track was missed in since its last fit
        t_people = [None] * gap + t_people
        t_steps = list(range(st.last_step + 1, t_steps[0])) + t_steps
    rows = lambda msg: [{"frame": frames[i].index, "stage": "fit", "track_id": tid, "message": msg}  # noqa: E731
                        for i in det]
    try:
        win = fit_track_window(job.body, t_people, t_steps, job.camera, job.config, seq, st, priors=job.priors)
    except Exception as e:  # noqa: BLE001 - one track's failure must not stop the run
        return None, rows(f"{type(e).__name__}: {e}"), None
    if win is None:
        return None, rows("not enough keypoints to start the track"), None
    return (win, per[det[0]].layout), [], None


def fit_window(job: WindowJob, frames, w_steps, states: dict, errors: list) -> tuple[WindowCheckpoint, dict]:
    """Track and fit one window.

    Args:
        job: the run's shared settings (its tracker is advanced).
        frames: the window's :class:`~smplify.video.inputs.Frame` objects (decoded, detected).
        w_steps: their processed-frame numbers.
        states: ``{track_id: TrackState}`` before the window.
        errors: the run's errors before the window.
    Returns:
        the window's checkpoint and ``{track_id: why it was not fitted}``.
    """
    people_by_frame, win_errors = _track_people(job, frames, w_steps)
    tids = sorted({p.track_id for ps in people_by_frame if ps for p in ps})
    fits, skipped, new_states = {}, {}, dict(states)
    for tid in tids:
        fit, errs, why = _fit_track(job, tid, people_by_frame, w_steps, frames, states)
        win_errors += errs
        if why is not None:
            skipped[tid] = why
        if fit is not None:
            fits[tid] = fit
            new_states[tid] = fit[0].state
    ckpt = WindowCheckpoint([fr.index for fr in frames], people_by_frame, fits, new_states,
                            job.tracker.state_dict(), errors + win_errors)
    return ckpt, skipped


def write_window_frames(out, job: WindowJob, frames, w_steps, ckpt: WindowCheckpoint, skipped: dict) -> None:
    """Every readable frame's ``result.json``."""
    per_t = {tid: vout.frame_people(job.body, win, lay, job.camera) for tid, (win, lay) in ckpt.fits.items()}
    for fr, s, ps in zip(frames, w_steps, ckpt.people):
        if ps is None:
            continue
        fmap: dict = {}
        for tid in {p.track_id for p in ps}:
            if tid not in ckpt.fits:
                fmap[tid] = skipped.get(tid, "not fitted (see errors.json)")
                continue
            fmap[tid] = per_t[tid].get(s - int(ckpt.fits[tid][0].steps[0]), "not fitted")
        layout = ps[0].layout if ps else "coco17"
        res = vout.frame_result(job.body, job.model_spec, job.camera, fr.index, fr.path, ps, fmap, layout,
                                job.camera_source)
        vout.write_frame_result(out, res)
