"""Units and up axis of a scan: given, or detected from the size and shape of a person.

Units: a person is 0.5-2.5 m tall. The bounding box's largest extent (a standing or lying
person's height, a crouching one's a little less) is tried in metres, centimetres and
millimetres; the unit that puts it in that range wins. A unit the user gives is checked the same
way, so a millimetre scan read as metres (a 1700 m person) is an error naming the fix.

Up axis: given as ``+x``/``-x``/``+y``/``-y``/``+z``/``-z``, else the axis of largest spread
(principal component, snapped to a coordinate axis within 25 degrees, as scanners write them).
Its sign: a standing body has more surface above mid-height (torso, arms, head) than below (the
legs), so the side holding more of the scan's area (points, for a cloud) is up. The automatic
landmarks check this sign afterwards (:func:`smplify.register.landmarks_auto.detect_landmarks`).
"""

from __future__ import annotations

import numpy as np

from smplify.errors import ConfigError
from smplify.register.errors import ScanError

__all__ = ["UNITS", "UP_AXES", "PERSON_HEIGHT_M", "detect_units", "check_units", "up_rotation",
           "estimate_up", "rotation_to_y"]

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
UP_AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
#: heights (metres) a registrable person can have: a toddler to a very tall adult, arms up
PERSON_HEIGHT_M = (0.5, 2.6)


def _extent(points: np.ndarray) -> float:
    lo, hi = np.percentile(points, [0.5, 99.5], axis=0) if len(points) > 200 else (points.min(0), points.max(0))
    return float(np.max(hi - lo))


def detect_units(points: np.ndarray, source: str) -> tuple[str, float]:
    """``(unit, scale_to_m)`` that makes the scan person-sized.

    Raises:
        ScanError: no unit does (a room, a coin), naming the size found.
    """
    e = _extent(points)
    lo, hi = PERSON_HEIGHT_M
    for unit in ("m", "cm", "mm"):
        if lo <= e * UNITS[unit] <= hi:
            return unit, UNITS[unit]
    raise ScanError(f"{source}: the scan is {e:.4g} units across, no person's size in m, cm or mm "
                    f"({lo}-{hi} m); give its unit with --units m|cm|mm, or crop it to the person")


def check_units(points: np.ndarray, unit: str, source: str) -> float:
    """The scale of a unit the user gave, after checking the scan is person-sized in it.

    Raises:
        ConfigError: unknown unit. ScanError: the scan is not person-sized in that unit.
    """
    if unit not in UNITS:
        raise ConfigError(f"unknown unit {unit!r}; use one of {', '.join(UNITS)}")
    e = _extent(points) * UNITS[unit]
    lo, hi = PERSON_HEIGHT_M
    if not lo <= e <= hi:
        try:
            guess, _ = detect_units(points, source)
            hint = f"; it would be {_extent(points) * UNITS[guess]:.2f} m in {guess}: try --units {guess}"
        except ScanError:
            hint = "; crop the scan to the person"
        raise ScanError(f"{source}: with --units {unit} the scan is {e:.4g} m across, not a person "
                        f"({lo}-{hi} m){hint}")
    return UNITS[unit]


def rotation_to_y(up: np.ndarray) -> np.ndarray:
    """``(3, 3)`` the smallest rotation taking unit vector ``up`` to ``+y``."""
    up = np.asarray(up, np.float64) / np.linalg.norm(up)
    y = np.array([0.0, 1.0, 0.0])
    v = np.cross(up, y)
    c = float(up @ y)
    if np.linalg.norm(v) < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1.0 / (1.0 + c))


def up_rotation(axis: str) -> np.ndarray:
    """``(3, 3)`` rotation taking the named up axis of the input to ``+y``.

    Raises:
        ConfigError: an unknown axis name.
    """
    if axis not in UP_AXES:
        raise ConfigError(f"unknown up axis {axis!r}; use one of {', '.join(UP_AXES)}")
    v = np.zeros(3)
    v["xyz".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    R = rotation_to_y(v)
    return np.round(R)  # exact signed permutations for coordinate axes


def estimate_up(points: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """``(up (3,), description)``: the estimated up direction of a person's scan (input axes)."""
    w = np.ones(len(points)) if weights is None else np.asarray(weights, np.float64)
    c = np.average(points, axis=0, weights=w)
    X = points - c
    cov = (X * w[:, None]).T @ X / w.sum()
    evals, evecs = np.linalg.eigh(cov)
    axis = evecs[:, -1]
    k = int(np.argmax(np.abs(axis)))
    snapped = np.abs(axis[k]) > np.cos(np.radians(25))
    if snapped:
        axis = np.eye(3)[k] * np.sign(axis[k])
    h = X @ axis
    mid = 0.5 * (h.min() + h.max())
    above = w[h > mid].sum()
    if above < w[h <= mid].sum():
        axis = -axis
    name = (("+" if axis[k] > 0 else "-") + "xyz"[k]) if snapped else "pca"
    return axis, name
