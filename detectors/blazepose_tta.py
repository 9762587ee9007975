"""Test-time augmentation of the BlazePose landmark model: mirrored crops, and passes combined.

A pass on the horizontally mirrored crop sees a person with left and right swapped: its points
are mirrored back in the crop (``u -> 1 - u``), their names swapped (:data:`FLIP_PERM`), and its
world landmarks' x negated. Several passes on one person (the detector's ROI, its mirror, the ROI
the first pass's own alignment points give) are combined per point by a confidence-weighted
mean; where the passes disagree the point's confidence falls (:func:`combine_passes`), so the
fit's robust reprojection trusts it less.
"""

from __future__ import annotations

import numpy as np

from smplify.keypoints import get_layout

__all__ = ["FLIP_PERM", "TTA_MODES", "SECOND_EXPAND", "AGREE_FRAC", "SECOND_PRESENCE", "mirror_back", "agreeing",
           "combine_passes", "second_pass_refutes", "extra_pass_weights", "spread_confidence"]

#: ``tta`` settings of :class:`~smplify.detectors.blazepose.BlazePoseDetector`: ``"none"`` one
#: pass; ``"second"`` also a pass on the ROI from the first pass's alignment points (mediapipe's
#: tracking ROI); ``"flip"`` also the mirrored crop; ``"flip+second"`` both (the second pass
#: from the combined first two, itself mirrored too).
TTA_MODES = ("none", "second", "flip", "flip+second")

#: the second pass's ROI: the first pass's alignment points' circle times this (the first's:
#: 1.25, mediapipe's). Wider gives the model the limbs the first crop cut or squeezed (a raised
#: leg: Human3.6M S5's ankle 102 -> 34 px off); see docs/tuning.md "Detector".
SECOND_EXPAND = 1.5

#: a pass joins the first only when the median distance of their 33 points is under this
#: fraction of the first's box diagonal: a wider crop can lock onto a neighbour in a crowd
AGREE_FRAC = 0.05

#: see :func:`second_pass_refutes`: a wider look that neither agrees with the first pass nor
#: finds a person at this pose presence or more refutes the person (docs/tuning.md "Detector")
SECOND_PRESENCE = 0.98

#: see :func:`extra_pass_weights`
EXTRA_WEIGHT, EXTRA_SCALE = 0.25, 0.05

#: a point whose passes disagree by this fraction of the person's box diagonal (RMS) keeps
#: exp(-1/2) of its confidence (see :func:`spread_confidence`)
SPREAD_SCALE = 0.1


def _flip_perm() -> np.ndarray:
    # 33..38: the model's alignment points (body centre, scale points), not sided
    return np.array(get_layout("blazepose33").flip_permutation() + list(range(33, 39)))


#: ``(39,)`` index of each landmark's mirror image (left <-> right; the rest themselves)
FLIP_PERM = _flip_perm()


def mirror_back(uv: np.ndarray, conf: np.ndarray, world: np.ndarray):
    """A mirrored crop's outputs in the unmirrored crop's terms.

    Args:
        uv: ``(39, 2)`` crop-normalised points (0..1) of the pass on the mirrored crop.
        conf: ``(39,)`` their confidences.
        world: ``(39, 3)`` world landmarks in the (mirrored) crop's axes, metres.
    Returns:
        ``(uv, conf, world)`` mirrored back and with left and right swapped.
    """
    uv = np.asarray(uv, np.float64).copy()
    world = np.asarray(world, np.float32).copy()
    uv[:, 0] = 1.0 - uv[:, 0]
    world[:, 0] = -world[:, 0]
    return uv[FLIP_PERM], np.asarray(conf)[FLIP_PERM], world[FLIP_PERM]


def _diag(xy: np.ndarray) -> float:
    """The box diagonal of the body's 33 points ``xy (>= 33, 2)``, pixels (at least 1e-6)."""
    ext = np.ptp(xy[:33], axis=0)
    return max(float(np.hypot(ext[0], ext[1])), 1e-6)


def _median_gap(a, b) -> float:
    """Median distance of two passes' 33 points over ``a``'s box diagonal."""
    return float(np.median(np.linalg.norm(b.xy[:33] - a.xy[:33], axis=1))) / _diag(a.xy)


def agreeing(passes: list) -> list:
    """``passes`` without those whose 33 points lie, at the median, further than
    ``AGREE_FRAC`` x the first pass's box diagonal from the first's (the first is always kept)."""
    return [passes[0]] + [p for p in passes[1:] if _median_gap(passes[0], p) < AGREE_FRAC]


def second_pass_refutes(first, second) -> bool:
    """Whether the wider second pass says the first pass's person is a false one.

    A false person (the person detector's box on a limb of someone else, on furniture, on a
    truck's grille) is read by the first, tight crop as a body; in the x ``SECOND_EXPAND`` wider
    crop the landmark model reads something else (its median point further than ``AGREE_FRAC``
    x the first's box diagonal, the gate of :func:`agreeing`) and is less sure there is a person
    at all (pose presence under ``SECOND_PRESENCE``). A real person's wider look either agrees
    or stays sure (a neighbour it locks onto is a person): on the shared COCO / MPII / Human3.6M
    photos the real people's second passes that disagreed kept presence >= 0.998, the false
    people's fell to 0.24-0.93.
    """
    return second.presence < SECOND_PRESENCE and _median_gap(first, second) >= AGREE_FRAC


def spread_confidence(xy: np.ndarray, conf: np.ndarray):
    """Per-point mean, spread and confidence of ``P`` passes.

    Args:
        xy: ``(P, K, 2)`` image pixels; conf: ``(P, K)`` in [0, 1].
    Returns:
        ``(mean (K, 2) px, spread (K,) px, conf (K,))``: the confidence-weighted mean; the
        weighted RMS distance of the passes to it; the mean confidence times
        ``exp(-1/2 (spread / (SPREAD_SCALE x diag))^2)``, diag the mean's box diagonal over the
        first 33 points.
    """
    w = np.asarray(conf, np.float64) + 1e-3
    xy = np.asarray(xy, np.float64)
    mean = (xy * w[..., None]).sum(0) / w.sum(0)[:, None]
    spread = np.sqrt((w * ((xy - mean) ** 2).sum(-1)).sum(0) / w.sum(0))
    out = np.asarray(conf, np.float64).mean(0) * np.exp(-0.5 * (spread / (SPREAD_SCALE * _diag(mean))) ** 2)
    return mean, spread, out


def combine_passes(passes: list):
    """One :class:`~smplify.detectors.blazepose.LandmarkPass` from several on one person.

    Points and world landmarks: the means weighted by confidence x :func:`extra_pass_weights`;
    confidences: those of
    :func:`spread_confidence`; presence, ROI and the segmentation features: the first pass's
    (the one the person detector's ROI gave, so masks and presence read as without
    augmentation).
    """
    first = passes[0]
    if len(passes) == 1:
        return first
    xy = np.stack([p.xy for p in passes])
    conf = np.stack([p.conf for p in passes])
    _, _, c = spread_confidence(xy, conf)
    w = (conf + 1e-3) * extra_pass_weights(xy)
    mean = (xy * w[..., None]).sum(0) / w.sum(0)[:, None]
    world = (np.stack([p.world for p in passes]) * w[..., None]).sum(0) / w.sum(0)[:, None]
    return first._replace(xy=mean.astype(np.float32), conf=c.astype(np.float32),
                          world=world.astype(np.float32))


def extra_pass_weights(xy: np.ndarray) -> np.ndarray:
    """``(P, K)`` weight of each pass's point in the mean, against the first pass's.

    The first pass (the person detector's ROI) weighs 1; another pass's point weighs
    ``EXTRA_WEIGHT`` where it agrees with the first's, rising to 1 as they part by more than
    ``EXTRA_SCALE`` x the first's box diagonal: the tight first crop is the sharper where both
    read the same point, the wider one mends where the first cut or misread a limb.
    ``xy``: ``(P, K, 2)`` image pixels.
    """
    d = np.linalg.norm(xy - xy[0], axis=-1) / (EXTRA_SCALE * _diag(xy[0]))
    w = EXTRA_WEIGHT + (1.0 - EXTRA_WEIGHT) * (1.0 - np.exp(-0.5 * d ** 2))
    w[0] = 1.0
    return w
