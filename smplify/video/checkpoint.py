"""`WindowCheckpoint`: everything a video run keeps of one finished window, as one ``.npz``.

``OUT/windows/window_<w>.npz`` is written (atomically) after the window's per-frame results, so
a stopped run resumes from the last checkpoint with the same tracker and track states, and its
output equals an uninterrupted run's. Its keys (numpy only, no pickles; JSON strings for the
nested parts):

``frames (M,)``           the window's frame indices in the source
``people``                JSON: per frame the tracked detections (exact float32 values), or null
``tracker``               JSON: :meth:`~smplify.video.tracking.Tracker.state_dict` after the window
``errors``                JSON: every error of the run up to this window (see ``errors.json``)
``state_ids``             JSON: the tracks with a :class:`~smplify.video.sequence_fit.TrackState`
``s<id>_*``               that state (``TrackState.to_arrays``)
``fitted_ids``            JSON: the tracks fitted in this window, with for each
``w<id>_<pose|shape|global_orient|transl>``, ``w<id>_steps``, ``_detected``, ``_target``,
``_conf``, ``_layout``, ``_energy``, ``_in_layout``: its :class:`~smplify.video.sequence_fit.WindowFit`
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from smplify.keypoints import Keypoints2D
from smplify.util.atomic import atomic_save_npz

__all__ = ["WindowCheckpoint", "checkpoint_path"]

_PARAMS = ("pose", "shape", "global_orient", "transl")


def checkpoint_path(out_dir: Path, w: int) -> Path:
    return Path(out_dir) / "windows" / f"window_{w:05d}.npz"


def _people_to_json(people: list[Keypoints2D]) -> list[dict]:
    return [p.to_dict() | {"xy_exact": np.asarray(p.xy, np.float32).tolist(),
                           "conf_exact": np.asarray(p.conf, np.float32).tolist()} for p in people]


def _people_from_json(rows: list[dict]) -> list[Keypoints2D]:
    return [Keypoints2D(r["layout"], np.array(r["xy_exact"], np.float32), np.array(r["conf_exact"], np.float32),
                        None if r.get("bbox") is None else np.array(r["bbox"], np.float32), r.get("track_id"),
                        r.get("score")) for r in rows]


@dataclasses.dataclass
class WindowCheckpoint:
    """One finished window of a video run.

    Attributes:
        frames: ``(M,)`` int64 frame indices of the window in the source.
        people: per frame the tracked people (``track_id`` set), or ``None`` (unreadable frame).
        fits: ``{track_id: (WindowFit, in_layout)}`` of the tracks fitted in the window
            (``WindowFit.state`` is not kept here: ``states`` holds the live ones).
        states: ``{track_id: TrackState}`` after the window (every track fitted so far).
        tracker: the tracker's state after the window.
        errors: the run's errors up to and including this window.
    """

    frames: np.ndarray
    people: list
    fits: dict
    states: dict
    tracker: dict
    errors: list

    def save(self, path: Path) -> Path:
        """Write the checkpoint atomically."""
        arrays = {"frames": np.asarray(self.frames, np.int64),
                  "people": np.asarray(json.dumps([None if p is None else _people_to_json(p) for p in self.people])),
                  "tracker": np.asarray(json.dumps(self.tracker)), "errors": np.asarray(json.dumps(self.errors)),
                  "state_ids": np.asarray(json.dumps(sorted(self.states))),
                  "fitted_ids": np.asarray(json.dumps(sorted(self.fits)))}
        for tid, st in self.states.items():
            arrays |= st.to_arrays(f"s{tid}_")
        for tid, (win, in_layout) in self.fits.items():
            pre = f"w{tid}_"
            arrays |= {pre + k: v for k, v in win.params.items()}
            arrays |= {pre + "steps": win.steps, pre + "detected": win.detected, pre + "target": win.target,
                       pre + "conf": win.conf, pre + "layout": np.asarray(win.layout),
                       pre + "energy": np.asarray(win.energy), pre + "in_layout": np.asarray(in_layout)}
        return atomic_save_npz(path, arrays)

    @classmethod
    def load(cls, path: Path) -> "WindowCheckpoint | None":
        """The checkpoint at ``path``, or ``None`` when it is missing or damaged (then redone)."""
        from smplify.video.sequence_fit import TrackState, WindowFit

        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
            fits = {}
            for tid in json.loads(str(d["fitted_ids"])):
                pre = f"w{tid}_"
                win = WindowFit(d[pre + "steps"], d[pre + "detected"], {k: d[pre + k] for k in _PARAMS},
                                str(d[pre + "layout"]), d[pre + "target"], d[pre + "conf"],
                                float(d[pre + "energy"]), None)
                fits[int(tid)] = (win, str(d[pre + "in_layout"]))
            return cls(d["frames"], [None if p is None else _people_from_json(p) for p in json.loads(str(d["people"]))],
                       fits, {int(t): TrackState.from_arrays(d, f"s{t}_") for t in json.loads(str(d["state_ids"]))},
                       json.loads(str(d["tracker"])), json.loads(str(d["errors"])))
        except Exception:  # noqa: BLE001 - a damaged checkpoint is redone
            return None
