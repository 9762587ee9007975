"""Per-person quality flags: reprojection error, keypoints used, warnings."""

from __future__ import annotations

import numpy as np

from smplify.fitting.result import FitQuality

__all__ = ["assess_fit", "usable_keypoints", "NOT_ENOUGH_KEYPOINTS"]

NOT_ENOUGH_KEYPOINTS = "not enough keypoints"

#: Keypoints whose bounding box is smaller than this (pixels, its diagonal) carry no pose: identical
#: points, or a whole person inside one pixel.
MIN_SPREAD_PX = 2.0


def usable_keypoints(xy: np.ndarray, conf_ok: np.ndarray, image_size: tuple[int, int]) -> tuple[int, str]:
    """How many keypoints a person can be fitted from, and why it is fewer than the confident ones.

    Args:
        xy: ``(K, 2)`` keypoints, pixels; conf_ok: ``(K,)`` bool, confident and valid for the model.
        image_size: ``(W, H)`` pixels.

    Returns:
        ``(n, why)``: points count only within one image size of the image's edges (a body 1e7 px
        away, or thousands of px outside, is not in this picture); ``n`` is 0 when the counted
        points span under :data:`MIN_SPREAD_PX` (no pose to fit). ``why`` is ``""`` or the reason.
    """
    w, h = float(image_size[0]), float(image_size[1])
    finite = np.isfinite(xy).all(1)
    ok = conf_ok & finite
    near = ok & (xy[:, 0] >= -w) & (xy[:, 0] <= 2 * w) & (xy[:, 1] >= -h) & (xy[:, 1] <= 2 * h)
    n = int(near.sum())
    if n < int(ok.sum()):
        why = f"{int(ok.sum()) - n} confident keypoints lie over one image size outside the image"
    else:
        why = ""
    if n:
        pts = xy[near]
        if float(np.hypot(*(pts.max(0) - pts.min(0)))) < MIN_SPREAD_PX:
            return 0, f"the keypoints span under {MIN_SPREAD_PX:g} px (identical points)"
    return n, why


_LOWER = ("left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
          "left_big_toe", "right_big_toe")
_TORSO = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")


def assess_fit(energy: float, fit_xy: np.ndarray, target_xy: np.ndarray, used: np.ndarray,
               names, person_height_px: float, image_size: tuple[int, int],
               depth_m: float, extra_warnings=()) -> FitQuality:
    """Quality flags of one fitted person.

    Args:
        energy: final objective.
        fit_xy: ``(K, 2)`` reprojected model keypoints, pixels; target_xy: ``(K, 2)`` input, pixels.
        used: ``(K,)`` bool, keypoints that entered the fit.
        names: the ``K`` joint names (fit layout).
        person_height_px: 2D height of the person, pixels.
        image_size: ``(W, H)``.
        depth_m: the fitted root depth, metres.
        extra_warnings: warnings from the fitter (e.g. ambiguous facing).
    """
    used = np.asarray(used, bool)
    err = np.linalg.norm(fit_xy - target_xy, axis=-1)[used]
    med = float(np.median(err)) if err.size else float("nan")
    frac = med / max(person_height_px, 1.0)
    used_names = tuple(n for n, u in zip(names, used) if u)
    warn = list(extra_warnings)
    s = set(used_names)
    if not any(n in s for n in _LOWER):
        warn.append("only upper body visible")
    torso = sum(n in s for n in _TORSO)
    if torso < 3 or person_height_px < 40:
        warn.append("depth poorly constrained")
    W, H = image_size
    t = target_xy[used]
    if t.size and ((t[:, 0] < 0).any() or (t[:, 1] < 0).any() or (t[:, 0] > W).any() or (t[:, 1] > H).any()):
        warn.append("partly outside the image")
    if np.isfinite(frac) and frac > 0.05:
        warn.append(f"high reprojection error ({frac * 100:.1f}% of person height)")
    if not np.isfinite(depth_m) or depth_m <= 0.2:
        warn.append("depth implausible")
    return FitQuality(float(energy), med, float(frac), int(used.sum()), used_names, tuple(warn))
