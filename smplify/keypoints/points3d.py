"""`Keypoints3D`: one person's 3D keypoints from a detector or a file, carried beside the 2D ones.

Sources: BlazePose's world landmarks (``source="blazepose_world"``), the hand model's world
landmarks, ONNX models with a 3D output, and users' files (a lifter's output; see
:mod:`smplify.detectors.keypoints3d_file`). They are a cue for the fit, never ground truth: each
point has its own confidence, and the frame says which of their properties can be trusted.

Frames (``Keypoints3D.frame``):

- ``"camera"``: the image's camera coordinates (OpenCV: x right, y down, z forward, origin at the
  camera centre), metres. Positions, directions and lengths are all meaningful.
- ``"camera_axes"``: the camera's axes (x right, y down, z away from the camera), metres, with an
  origin of the source's own choosing (BlazePose: the midpoint of the hips). Bone vectors,
  directions and lengths are meaningful; absolute positions are not.
- ``"unknown"``: a frame of the source's own with unknown rotation (a lifter's canonical
  frame, a mocap world). Only lengths and the angles between bones are meaningful.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.errors import ShapeError
from smplify.keypoints.layouts import get_layout

__all__ = ["Keypoints3D", "FRAMES", "clean_points"]

FRAMES = ("camera", "camera_axes", "unknown")


def clean_points(points, conf, layout, what: str, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """``(K, dim)`` points and ``(K,)`` confidences of ``layout`` as read-only float32, checked.

    A non-finite point gets confidence 0 and coordinates 0; confidences are clipped to [0, 1].
    ``what`` names the points in the error (``"Keypoints2D.xy"``).
    """
    pts = np.asarray(points, dtype=np.float32)
    c = np.asarray(conf, dtype=np.float32)
    k = len(layout)
    if pts.shape != (k, dim):
        raise ShapeError(f"{what} for layout {layout.name!r} has shape {pts.shape}, expected ({k}, {dim})")
    if c.shape != (k,):
        raise ShapeError(f"{what.split('.')[0]}.conf for layout {layout.name!r} has shape {c.shape}, "
                         f"expected ({k},)")
    bad = ~np.isfinite(pts).all(axis=1) | ~np.isfinite(c)
    pts = np.where(bad[:, None], 0.0, pts).astype(np.float32)
    c = np.where(bad, 0.0, np.clip(c, 0.0, 1.0)).astype(np.float32)
    pts.setflags(write=False)
    c.setflags(write=False)
    return pts, c


@dataclasses.dataclass(frozen=True, eq=False)
class Keypoints3D:
    """One person's 3D keypoints.

    Attributes:
        layout: layout name (see :mod:`smplify.keypoints.layouts`); when carried by a
            :class:`~smplify.keypoints.Keypoints2D` it is the 2D points' layout, point for point.
        xyz: ``(K, 3)`` float32 metres in ``frame``. Missing points may hold any finite value.
        conf: ``(K,)`` float32 confidences in ``[0, 1]``; 0 means missing.
        frame: one of :data:`FRAMES` (see the module docstring).
        source: where the points came from, e.g. ``"blazepose_world"``, ``"file"``, ``"onnx"``.

    Non-finite points get confidence 0 (and coordinates 0); confidences are clipped to [0, 1].
    """

    layout: str
    xyz: np.ndarray
    conf: np.ndarray
    frame: str = "unknown"
    source: str = "unknown"

    def __post_init__(self) -> None:
        lay = get_layout(self.layout)
        if self.frame not in FRAMES:
            raise ShapeError(f"Keypoints3D.frame {self.frame!r} is not one of {FRAMES}")
        xyz, conf = clean_points(self.xyz, self.conf, lay, "Keypoints3D.xyz", 3)
        object.__setattr__(self, "layout", lay.name)
        object.__setattr__(self, "xyz", xyz)
        object.__setattr__(self, "conf", conf)

    @property
    def num_visible(self) -> int:
        """Number of points with ``conf > 0``."""
        return int((self.conf > 0).sum())

    def to_layout(self, layout: str) -> "Keypoints3D":
        """The same points in another layout, matched by joint name (missing ones get conf 0)."""
        from smplify.keypoints.convert import convert_layout

        xyz, conf = convert_layout(self.xyz, self.conf, self.layout, layout)
        return dataclasses.replace(self, layout=get_layout(layout).name, xyz=xyz, conf=conf)

    def bone_vectors(self, pairs: list[tuple[str, str]]) -> tuple[np.ndarray, np.ndarray]:
        """``(E, 3)`` vectors ``b - a`` (metres) for joint-name pairs, and ``(E,)`` confidences
        (the smaller of the two ends'; 0 where a joint is missing or not in the layout)."""
        lay = get_layout(self.layout)
        vec = np.zeros((len(pairs), 3), np.float32)
        conf = np.zeros(len(pairs), np.float32)
        for e, (a, b) in enumerate(pairs):
            if a in lay.joints and b in lay.joints:
                ia, ib = lay.index(a), lay.index(b)
                vec[e] = self.xyz[ib] - self.xyz[ia]
                conf[e] = min(self.conf[ia], self.conf[ib])
        return vec, conf

    def to_dict(self) -> dict:
        """JSON-ready dict (lists of floats); :meth:`from_dict` reads it back."""
        return {"layout": self.layout, "frame": self.frame, "source": self.source,
                "xyz": self.xyz.round(5).tolist(), "conf": self.conf.round(4).tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Keypoints3D":
        return cls(d["layout"], np.asarray(d["xyz"], np.float32), np.asarray(d["conf"], np.float32),
                   frame=d.get("frame", "unknown"), source=d.get("source", "unknown"))
