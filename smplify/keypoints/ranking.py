"""People in a meaningful order: a score per detection, the mostly-outside and the duplicates left out.

A detector returns everyone it found, in its own order. :func:`rank_people` puts the person a
photo is about first and leaves out what is not a person to fit:

- **score** = landmark confidence x fraction of the body inside the image x prominence, where
  the confidence is the mean of the person's keypoint confidences, the fraction inside counts the
  keypoints that lie within the image (a detector's landmark model places the whole body, also
  the parts beyond the frame), and the prominence is the area of the box of the keypoints
  inside the image over the image's area (a photo's subject is framed large; without it a
  confident ghost beside the subject, such as a false detection along a raised leg, ranks first).
- **left out**: people with less than ``min_inside`` of the body inside the image, with fewer
  than ``min_landmarks`` keypoints of confidence >= 0.5, and duplicates of a better-scored
  person: one box mostly inside the other and the keypoints on each other's (the same person
  found twice, e.g. by two tiles of the detector).

All coordinates are pixels (x right, y down); nothing here knows of bodies or cameras.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from smplify.keypoints.keypoints2d import Keypoints2D

__all__ = ["RankingConfig", "Ranked", "person_score", "is_duplicate", "rank_people"]


@dataclasses.dataclass(frozen=True)
class RankingConfig:
    """Thresholds of :func:`rank_people`.

    Attributes:
        min_inside: least fraction of a person's keypoints inside the image, in [0, 1].
        min_landmarks: least number of keypoints with confidence >= 0.5.
        duplicate_overlap: two people whose smaller box lies at least this much inside the
            larger are duplicate candidates, in (0, 1].
        duplicate_distance: ... and duplicates when their shared confident keypoints lie, at the
            median, within this fraction of the larger box's diagonal of each other.
        max_people: keep at most this many (best first); ``None`` keeps all.
    """

    min_inside: float = 0.5
    min_landmarks: int = 6
    duplicate_overlap: float = 0.8
    duplicate_distance: float = 0.1
    max_people: int | None = None


@dataclasses.dataclass(frozen=True)
class Ranked:
    """The outcome of :func:`rank_people`.

    Attributes:
        people: the kept people, best first.
        scores: their scores, same order.
        dropped: ``(person, reason)`` of every person left out, in input order.
    """

    people: list[Keypoints2D]
    scores: list[float]
    dropped: list[tuple[Keypoints2D, str]]


def _inside(xy: np.ndarray, width: int, height: int) -> np.ndarray:
    return (xy[:, 0] >= 0) & (xy[:, 0] < width) & (xy[:, 1] >= 0) & (xy[:, 1] < height)


def person_score(kp: Keypoints2D, width: int, height: int) -> tuple[float, float]:
    """``(score, fraction inside)`` of one person in a ``width`` x ``height`` image (see the module)."""
    present = kp.conf > 0
    if not present.any():
        return 0.0, 0.0
    inside = _inside(kp.xy, width, height) & present
    frac = float(inside.sum() / present.sum())
    vis = kp.xy[inside]
    if len(vis) < 2:
        return 0.0, frac
    w, h = vis.max(0) - vis.min(0)
    prominence = float(max(w, 1.0) * max(h, 1.0) / (width * height))
    return float(kp.conf.mean()) * frac * prominence, frac


def _area(box: np.ndarray) -> float:
    return max(float((box[2] - box[0]) * (box[3] - box[1])), 1e-6)


def is_duplicate(a: Keypoints2D, b: Keypoints2D, cfg: RankingConfig = RankingConfig()) -> bool:
    """True when ``a`` and ``b`` are one person found twice: the smaller box lies mostly inside the
    larger and the confident keypoints they share lie on each other (same layout), or, across
    layouts, the two boxes nearly coincide."""
    if a.bbox is None or b.bbox is None:
        return False
    ba, bb = np.asarray(a.bbox, np.float64), np.asarray(b.bbox, np.float64)
    iw = max(0.0, min(ba[2], bb[2]) - max(ba[0], bb[0]))
    ih = max(0.0, min(ba[3], bb[3]) - max(ba[1], bb[1]))
    small, large = sorted((_area(ba), _area(bb)))
    if iw * ih / small < cfg.duplicate_overlap:
        return False
    if a.layout != b.layout:
        return iw * ih / large >= cfg.duplicate_overlap
    both = (a.conf >= 0.3) & (b.conf >= 0.3)
    if both.sum() < 3:
        return False
    big = ba if _area(ba) >= _area(bb) else bb
    diag = float(np.hypot(big[2] - big[0], big[3] - big[1]))
    d = np.linalg.norm(a.xy[both] - b.xy[both], axis=1)
    return float(np.median(d)) <= cfg.duplicate_distance * max(diag, 1.0)


def rank_people(people: Sequence[Keypoints2D], width: int, height: int,
                config: RankingConfig | None = None) -> Ranked:
    """Score, filter, de-duplicate and order the people of one ``width`` x ``height`` image.

    Returns:
        :class:`Ranked`; ``people`` best first (ties keep the input order).
    """
    cfg = config or RankingConfig()
    scored, dropped = [], []
    for i, kp in enumerate(people):
        score, frac = person_score(kp, width, height)
        n_conf = int((kp.conf >= 0.5).sum())
        if frac < cfg.min_inside:
            dropped.append((i, kp, f"mostly outside the image ({frac:.0%} of the body inside)"))
        elif n_conf < cfg.min_landmarks:
            dropped.append((i, kp, f"too few confident keypoints ({n_conf}, need {cfg.min_landmarks})"))
        else:
            scored.append((score, i, kp))
    scored.sort(key=lambda t: (-t[0], t[1]))
    kept: list[tuple[float, int, Keypoints2D]] = []
    for score, i, kp in scored:
        if any(is_duplicate(kp, k, cfg) for _, _, k in kept):
            dropped.append((i, kp, "a duplicate of a better-scored person"))
        else:
            kept.append((score, i, kp))
    if cfg.max_people is not None:
        for _, i, kp in kept[cfg.max_people:]:
            dropped.append((i, kp, f"beyond --max-people {cfg.max_people}"))
        kept = kept[: cfg.max_people]
    dropped.sort(key=lambda t: t[0])
    return Ranked([k for _, _, k in kept], [s for s, _, _ in kept], [(kp, why) for _, kp, why in dropped])
