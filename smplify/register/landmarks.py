"""3D landmarks of a scan: named body points that give the registration a semantically right start.

A landmark file names points of the BlazePose-33 layout (``nose``, ``left_shoulder``, ...,
``right_foot_index``; the COCO-17 names are among them) in the scan file's own coordinates and
units:

- JSON: ``{"nose": [x, y, z], "left_shoulder": [x, y, z], ...}`` or ``{"landmarks": {...}}``;
- CSV / TXT: lines ``name,x,y,z`` (a header line is allowed).

At least 4 points, not all on one line, are needed for an alignment. Automatic landmarks come
from :mod:`smplify.register.landmarks_auto`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from smplify.errors import InputFileError, LayoutError
from smplify.keypoints.layouts import get_layout
from smplify.register.scan import Scan

__all__ = ["Landmarks", "read_landmarks", "LANDMARK_NAMES", "MIN_LANDMARKS"]

LANDMARK_NAMES = get_layout("blazepose33").joints
MIN_LANDMARKS = 4


@dataclasses.dataclass
class Landmarks:
    """Landmarks in the registration frame (metres, +y up).

    Attributes:
        points: ``(33, 3)`` in BlazePose-33 order (zeros where missing).
        weight: ``(33,)`` in [0, 1] (0 = missing).
        source: ``"file:PATH"`` or ``"auto"``.
        views: for automatic landmarks, the number of rendered views each point was seen in.
        bone_dir, bone_conf: ``(E, 3)`` unit limb-bone directions and ``(E,)`` confidences of
            the detector's guess from a single-view scan's sensor side (:mod:`smplify.register.bone_cue`),
            or ``None``.
    """

    points: np.ndarray
    weight: np.ndarray
    source: str
    views: np.ndarray | None = None
    bone_dir: np.ndarray | None = None
    bone_conf: np.ndarray | None = None

    @property
    def count(self) -> int:
        return int((self.weight > 0).sum())

    def to_dict(self) -> dict:
        return {"source": self.source,
                "points": {n: [round(float(c), 5) for c in p] for n, p, w in
                           zip(LANDMARK_NAMES, self.points, self.weight) if w > 0}}


def _parse(path: Path) -> dict[str, list[float]]:
    try:
        text = path.read_text()
    except OSError as e:
        raise InputFileError(f"{path}: cannot read the landmark file ({e.strerror or e})") from None
    if path.suffix.lower() == ".json":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise InputFileError(f"{path}: not valid JSON ({e}); write {{\"nose\": [x, y, z], ...}}") from None
        d = d.get("landmarks", d) if isinstance(d, dict) else d
        if not isinstance(d, dict):
            raise InputFileError(f"{path}: expected an object of name -> [x, y, z]")
        return d
    out = {}
    for ln in text.splitlines():
        parts = [p.strip() for p in ln.replace(";", ",").split(",")] if "," in ln or ";" in ln else ln.split()
        if len(parts) != 4 or parts[0].startswith("#"):
            continue
        try:
            out[parts[0]] = [float(v) for v in parts[1:]]
        except ValueError:
            continue  # a header line
    return out


def read_landmarks(path: str | Path, scan: Scan) -> Landmarks:
    """Read a landmark file (see the module doc) into ``scan``'s registration frame.

    Raises:
        InputFileError: unreadable or malformed. LayoutError: an unknown landmark name.
    """
    path = Path(path)
    raw = _parse(path)
    pts, w = np.zeros((len(LANDMARK_NAMES), 3)), np.zeros(len(LANDMARK_NAMES))
    for name, xyz in raw.items():
        if name not in LANDMARK_NAMES:
            raise LayoutError(f"{path}: unknown landmark {name!r}; use BlazePose-33 names such as "
                              "nose, left_shoulder, right_hip, left_ankle")
        a = np.asarray(xyz, np.float64)
        if a.shape != (3,) or not np.isfinite(a).all():
            raise InputFileError(f"{path}: landmark {name!r} must be three finite numbers, got {xyz!r}")
        k = LANDMARK_NAMES.index(name)
        pts[k] = (a * scan.scale_to_m) @ scan.rotation.T
        w[k] = 1.0
    sel = pts[w > 0]
    if len(sel) < MIN_LANDMARKS or np.linalg.svd(sel - sel.mean(0), compute_uv=False)[1] < 1e-3:
        raise InputFileError(f"{path}: {len(sel)} usable landmarks; give at least {MIN_LANDMARKS} that are "
                             "not all on one line (e.g. both shoulders and both hips)")
    return Landmarks(pts, w, f"file:{path}")
