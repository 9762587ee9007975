"""Link people across frames: box IoU + keypoint similarity, Hungarian assignment.

Every frame's people are matched to the live tracks by maximising
``similarity = iou_weight * IoU(box) + center_weight * near(box centres) + rest * OKS(keypoints)`` with
:func:`scipy.optimize.linear_sum_assignment`, where a track's box and keypoints are moved by its
last observed velocity over the gap (so a person walking behind something for a few frames is
found again where they should be). ``OKS`` is the COCO-style keypoint similarity
``mean_k exp(-d_k^2 / (2 (kappa * s)^2))`` over the keypoints both see, ``s`` the box diagonal.
Confirmed tracks (seen ``min_hits`` times) are matched before new ones, and a detection whose box
area is far from the track's (a partial or merged detection) is not linked to it. Pairs below
``min_similarity`` are not matched; unmatched people start new tracks; a track not seen for more
than ``max_age`` processed frames ends (its ID is never reused).

Ghosts: the frames' people come in de-duplicated (:func:`smplify.keypoints.ranking.rank_people`),
and a track that has lain inside a longer track's person in every frame of its life so far (most
of its confident keypoints within that person's box, ``cover_overlap``) is a duplicate of it: its
detections are dropped, and it gets an ID only once it is seen on its own. A real person who
walks in behind another is kept from the first frame they are seen apart. A window's new track
also needs ``min_frames`` detections (:meth:`Tracker.track_window`), so a false detection that
flickers for a few frames gets no track.

The tracker's state is a JSON-ready dict (:meth:`Tracker.state_dict`) so a resumed run continues
with exactly the IDs an uninterrupted run would give.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import linear_sum_assignment

from smplify.keypoints import Keypoints2D

__all__ = ["Tracker", "TrackerConfig", "box_iou", "keypoint_similarity"]


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings.

    Attributes:
        iou_weight: weight of the box IoU in the similarity.
        center_sigma: the box-centre proximity is ``exp(-d^2 / (2 (center_sigma * diag)^2))``.
        center_weight: weight of the box-centre proximity (it
            bridges pose changes that move the box a lot, e.g. a person lying down); the rest
            (``1 - iou_weight - center_weight``) is the keypoint similarity.
        min_similarity: pairs less similar than this are not linked.
        max_age: frames (processed frames, after ``--every``) a lost track waits to be found again.
        kappa: keypoint tolerance as a fraction of the box diagonal.
        min_conf: keypoints below this confidence are ignored by the similarity.
        min_hits: a track seen this often is *confirmed*: confirmed tracks are matched first, so
            a short-lived false detection never takes a real person's detection.
        max_predict: a lost track is moved by its velocity for at most this many frames (longer
            extrapolations of a jumpy box drift away from where the person reappears).
        max_area_ratio: a detection whose box area differs from the track's by more than this
            factor (a partial or merged detection) is not linked to it.
        cover_overlap: a person is covered by another when this fraction of its confident
            keypoints lies inside the other's box (see the module docstring on ghosts).
        min_frames: a new track of a window (:meth:`Tracker.track_window`) counts once it has
            been seen in this many frames; sparser ones are false detections that flicker, such
            as the "person" lying on the table edge in 4 of the 100 frames of
            ``samples/pose2sim_single_person.mp4``.
    """

    iou_weight: float = 0.4
    center_weight: float = 0.2
    center_sigma: float = 0.35
    min_similarity: float = 0.15
    max_age: int = 30
    kappa: float = 0.1
    min_conf: float = 0.3
    min_hits: int = 3
    max_predict: int = 1
    max_area_ratio: float = 4.0
    cover_overlap: float = 0.7
    min_frames: int = 5


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N, M)`` IoU of boxes ``a`` ``(N, 4)`` and ``b`` ``(M, 4)``, ``(x0, y0, x1, y1)`` pixels."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = lambda c: np.clip(c[:, 2] - c[:, 0], 0, None) * np.clip(c[:, 3] - c[:, 1], 0, None)  # noqa: E731
    union = area(a)[:, None] + area(b)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-9), 0.0)


def keypoint_similarity(xy_a: np.ndarray, conf_a: np.ndarray, xy_b: np.ndarray, conf_b: np.ndarray,
                        scale: float, kappa: float = 0.1, min_conf: float = 0.3) -> float:
    """OKS-like similarity in ``[0, 1]`` of two people's ``(K, 2)`` keypoints (same layout), pixels;
    ``scale`` is the person size (box diagonal, px). 0 when they share fewer than 3 keypoints."""
    both = (np.asarray(conf_a) >= min_conf) & (np.asarray(conf_b) >= min_conf)
    if both.sum() < 3:
        return 0.0
    d2 = ((np.asarray(xy_a)[both] - np.asarray(xy_b)[both]) ** 2).sum(-1)
    s = max(float(scale) * kappa, 1.0)
    return float(np.exp(-d2 / (2 * s * s)).mean())


def _box_of(kp: Keypoints2D) -> np.ndarray:
    if kp.bbox is not None:
        return np.asarray(kp.bbox, np.float64)
    return np.zeros(4)


def _covered(p: Keypoints2D, by: Keypoints2D, overlap: float) -> bool:
    """Whether most of ``p``'s confident keypoints lie inside ``by``'s box."""
    pts = p.xy[p.conf >= 0.5]
    if len(pts) < 3 or by.bbox is None:
        return False
    b = np.asarray(by.bbox)
    inside = (pts[:, 0] >= b[0]) & (pts[:, 0] <= b[2]) & (pts[:, 1] >= b[1]) & (pts[:, 1] <= b[3])
    return float(inside.mean()) >= overlap


class Tracker:
    """Assigns ``track_id`` to the people of successive frames (see the module docstring)."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.next_id = 0  # public IDs, given to tracks seen on their own
        self.next_key = 0  # every track's own key
        # key, id (None while a ghost), box, xy, conf, layout, step, vel (px/step), hits, covered
        self.tracks: list[dict] = []

    def update(self, people: list[Keypoints2D], step: int) -> list[Keypoints2D]:
        """Match ``people`` of processed frame number ``step`` (0, 1, 2, ... after ``--every``).

        One frame cannot look ahead: a new track gets its ID at once unless it is a ghost (see
        :meth:`track_window`, which also leaves out sparse tracks).

        Returns:
            the people of real tracks (input order) with ``track_id`` set.
        """
        return self.track_window([people], [step], min_frames=1)[0]

    def track_window(self, frames: list[list[Keypoints2D] | None], steps: list[int],
                     min_frames: int | None = None) -> list[list[Keypoints2D] | None]:
        """Link the people of a window of frames (``None``: an unreadable frame, kept as ``None``).

        A track without an ID gets one at the end of the window (in order of first appearance)
        when it has been seen in at least ``min_frames`` frames (default
        :attr:`TrackerConfig.min_frames`, at most the window's readable frames) and not always as a ghost;
        until then its people are left out. Returns each frame's people of real tracks, input order, ``track_id`` set.
        """
        readable = sum(fr is not None for fr in frames)
        need = min(self.config.min_frames if min_frames is None else int(min_frames), max(readable, 1))
        linked = [None if ps is None else list(zip(ps, self._frame(ps, s))) for ps, s in zip(frames, steps)]
        for fr in linked:
            for _, t in fr or []:
                if t["id"] is None and t["hits"] >= need and t["covered"] < t["hits"]:
                    t["id"], self.next_id = self.next_id, self.next_id + 1
        return [None if fr is None else [p.with_track_id(int(t["id"])) for p, t in fr if t["id"] is not None]
                for fr in linked]

    def _frame(self, people: list[Keypoints2D], step: int) -> list[dict]:
        """Match one frame's people; their tracks. Counts the frames each young track spends
        covered by a longer track's person."""
        cfg = self.config
        self.tracks = [t for t in self.tracks if step - t["step"] <= cfg.max_age]
        keys = self._match(people, step)
        by_key = {t["key"]: t for t in self.tracks}
        for j, (p, k) in enumerate(zip(people, keys)):
            t = by_key[k]
            if t["id"] is not None:
                continue
            covered = any(_covered(p, q, cfg.cover_overlap) for i, q in enumerate(people)
                          if i != j and by_key[keys[i]]["hits"] > t["hits"])
            if covered and t["covered"] == t["hits"] - 1:
                t["covered"] += 1  # a ghost so far: inside a longer track's person in every frame
        return [by_key[k] for k in keys]

    def _match(self, people: list[Keypoints2D], step: int) -> list[int]:
        """Each person's track key: matched to a live track, else a new one."""
        cfg = self.config
        n, m = len(self.tracks), len(people)
        keys: list[int | None] = [None] * m
        if n and m:
            sim = self._similarity(people, step)
            confirmed = np.array([t["hits"] >= cfg.min_hits for t in self.tracks])
            free = np.ones(m, bool)
            for group in (np.flatnonzero(confirmed), np.flatnonzero(~confirmed)):
                cols_free = np.flatnonzero(free)
                if not len(group) or not len(cols_free):
                    continue
                sub = sim[np.ix_(group, cols_free)]
                rows, cols = linear_sum_assignment(-sub)
                for r, c in zip(rows, cols):
                    if sub[r, c] >= cfg.min_similarity:
                        ti, pj = int(group[r]), int(cols_free[c])
                        keys[pj] = self.tracks[ti]["key"]
                        free[pj] = False
                        self._observe(self.tracks[ti], people[pj], step)
        for j, p in enumerate(people):
            if keys[j] is None:
                keys[j], self.next_key = self.next_key, self.next_key + 1
                self.tracks.append({"key": keys[j], "id": None, "box": _box_of(p).tolist(),
                                    "xy": np.asarray(p.xy).tolist(), "conf": np.asarray(p.conf).tolist(),
                                    "layout": p.layout, "step": step, "vel": [0.0, 0.0], "hits": 1, "covered": 0})
        return keys

    def _similarity(self, people: list[Keypoints2D], step: int) -> np.ndarray:
        """``(tracks, people)`` similarity of each live track (moved by its velocity) to each person."""
        cfg = self.config
        sim = np.zeros((len(self.tracks), len(people)))
        pred = []
        for t in self.tracks:
            shift = np.asarray(t["vel"]) * min(step - t["step"], cfg.max_predict)
            pred.append((np.asarray(t["box"]) + np.r_[shift, shift], np.asarray(t["xy"]) + shift))
        iou = box_iou(np.stack([p[0] for p in pred]), np.stack([_box_of(p) for p in people]))
        area = lambda b: max(float(b[2] - b[0]) * float(b[3] - b[1]), 1.0)  # noqa: E731
        for i, t in enumerate(self.tracks):
            box = pred[i][0]
            diag = float(np.hypot(box[2] - box[0], box[3] - box[1]))
            for j, p in enumerate(people):
                pb = _box_of(p)
                if not (1.0 / cfg.max_area_ratio <= area(box) / area(pb) <= cfg.max_area_ratio):
                    continue  # a partial or merged detection: never this track
                oks = 0.0
                if p.layout == t["layout"]:
                    oks = keypoint_similarity(pred[i][1], t["conf"], p.xy, p.conf, diag, cfg.kappa, cfg.min_conf)
                d = 0.5 * (pb[:2] + pb[2:]) - 0.5 * (box[:2] + box[2:])
                near = float(np.exp(-(d @ d) / (2 * (cfg.center_sigma * max(diag, 1.0)) ** 2)))
                sim[i, j] = (cfg.iou_weight * iou[i, j] + cfg.center_weight * near
                             + (1 - cfg.iou_weight - cfg.center_weight) * oks)
        return sim

    @staticmethod
    def _observe(t: dict, p: Keypoints2D, step: int) -> None:
        box = _box_of(p)
        old = np.asarray(t["box"])
        gap = max(step - t["step"], 1)
        c_new = 0.5 * (box[:2] + box[2:])
        c_old = 0.5 * (old[:2] + old[2:])
        vel = (c_new - c_old) / gap
        t["vel"] = (0.5 * np.asarray(t["vel"]) + 0.5 * vel).tolist() if t["hits"] > 1 else vel.tolist()
        t.update(box=box.tolist(), xy=np.asarray(p.xy).tolist(), conf=np.asarray(p.conf).tolist(),
                 layout=p.layout, step=step, hits=t["hits"] + 1)

    def state_dict(self) -> dict:
        """JSON-ready state (for resuming)."""
        return {"next_id": self.next_id, "next_key": self.next_key, "tracks": [dict(t) for t in self.tracks]}

    def load_state_dict(self, state: dict) -> None:
        self.next_id = int(state["next_id"])
        self.next_key = int(state["next_key"])
        self.tracks = [dict(t) for t in state["tracks"]]
