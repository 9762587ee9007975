"""People in a meaningful order: a score per detection, the mostly-outside and the duplicates left out.

A detector returns everyone it found, in its own order. :func:`rank_people` puts the person a
photo is about first and leaves out what is not a person to fit:

- **score** = landmark confidence x fraction of the body inside the image x prominence, where
  the confidence is the mean of the person's body keypoint confidences (hand and face points
  left out), the fraction inside counts the
  keypoints that lie within the image (a detector's landmark model places the whole body, also
  the parts beyond the frame), and the prominence is the area of the box of the keypoints
  inside the image over the image's area (a photo's subject is framed large; without it a
  confident ghost beside the subject, such as a false detection along a raised leg, ranks first).
- **left out**: people with less than ``min_inside`` of the body inside the image, with fewer
  than ``min_landmarks`` keypoints of confidence >= 0.5 or a mean confidence below
  ``min_confidence``, and duplicates of a better-scored
  person: confident keypoints inside that person's box and on that person's keypoints (the same
  person found twice, whole or in part, e.g. by two tiles of the detector). The thresholds were
  set on the ghosts of ``samples/pose2sim_single_person.mp4``: their keypoints lie 73-100 %
  inside the subject's box at a median 0.04-0.13 box diagonals from the subject's keypoints; the
  bystander beside the subject, 0 % and 0.39.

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
        min_confidence: least mean keypoint confidence (the false detections in the trees of
            the shared two-person sports clip have 0.21-0.28; the real people of the shared
            photos and clips 0.34 and more).
        duplicate_overlap: a person whose confident keypoints lie this much (a fraction) inside
            a better-scored person's box is a duplicate candidate, in (0, 1].
        duplicate_distance: ... and a duplicate when those keypoints lie, at the median, within
            this fraction of the other's box diagonal of one of the other's confident keypoints.
        max_people: keep at most this many (best first); ``None`` keeps all.
    """

    min_inside: float = 0.5
    min_landmarks: int = 6
    min_confidence: float = 0.3
    duplicate_overlap: float = 0.7
    duplicate_distance: float = 0.15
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


def body_confidence(kp: Keypoints2D) -> float:
    """The mean confidence of ``kp``'s body points: the hand points (``left_thumb1``...,
    ``*_hand_root``) and face points (``face*``, ``mp_face*``) a detector adds are left out, so
    that a face it did not find (a person seen from behind, a pixelated face) does not make the
    body's points look faint."""
    from smplify.keypoints import get_layout
    from smplify.keypoints.parts import part_classes

    names = get_layout(kp.layout).joints
    part = part_classes(names) != 0
    conf = kp.conf if len(names) != len(kp.conf) or part.all() else kp.conf[~part]
    return float(conf.mean())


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
    return body_confidence(kp) * frac * prominence, frac


def _area(box: np.ndarray) -> float:
    return max(float((box[2] - box[0]) * (box[3] - box[1])), 1e-6)


def is_duplicate(a: Keypoints2D, b: Keypoints2D, cfg: RankingConfig = RankingConfig()) -> bool:
    """True when ``a`` repeats (part of) ``b``: most of ``a``'s confident keypoints lie inside
    ``b``'s box, each near one of ``b``'s confident keypoints (any joint: a partial detection
    often swaps left and right). Across layouts: the two boxes nearly coincide."""
    if a.bbox is None or b.bbox is None:
        return False
    bb = np.asarray(b.bbox, np.float64)
    if a.layout != b.layout:
        ba = np.asarray(a.bbox, np.float64)
        iw = max(0.0, min(ba[2], bb[2]) - max(ba[0], bb[0]))
        ih = max(0.0, min(ba[3], bb[3]) - max(ba[1], bb[1]))
        return iw * ih / max(_area(ba), _area(bb)) >= cfg.duplicate_overlap
    pa, pb = a.xy[a.conf >= 0.5], b.xy[b.conf >= 0.5]
    if len(pa) < 3 or len(pb) < 3:
        return False
    inside = (pa[:, 0] >= bb[0]) & (pa[:, 0] <= bb[2]) & (pa[:, 1] >= bb[1]) & (pa[:, 1] <= bb[3])
    if inside.mean() < cfg.duplicate_overlap:
        return False
    diag = max(float(np.hypot(bb[2] - bb[0], bb[3] - bb[1])), 1.0)
    nearest = np.linalg.norm(pa[:, None] - pb[None], axis=-1).min(1)
    return float(np.median(nearest)) <= cfg.duplicate_distance * diag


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
        elif body_confidence(kp) < cfg.min_confidence:
            dropped.append((i, kp, f"keypoints too faint (mean confidence {body_confidence(kp):.2f})"))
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
