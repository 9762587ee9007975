"""`Keypoints2D`: one person's 2D keypoints in one image, the detectors' output type.

Besides the 2D points a person may carry 3D keypoints (:class:`~smplify.keypoints.points3d.Keypoints3D`,
same layout, e.g. BlazePose's world landmarks) and a mask
(:class:`~smplify.keypoints.person_mask.PersonMask`); both are optional and ``None`` when the
source gives none.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.errors import ConfigError, ShapeError
from smplify.keypoints.layouts import get_layout
from smplify.keypoints.person_mask import PersonMask
from smplify.keypoints.points3d import Keypoints3D, clean_points

__all__ = ["Keypoints2D"]


@dataclasses.dataclass(frozen=True, eq=False)
class Keypoints2D:
    """One person's 2D keypoints.

    Attributes:
        layout: layout name (see :mod:`smplify.keypoints.layouts`), e.g. ``"coco17"``.
        xy: ``(K, 2)`` float32 pixel coordinates, x right, y down, origin at the top-left
            corner of the top-left pixel. Missing points may hold any finite value.
        conf: ``(K,)`` float32 confidences in ``[0, 1]``; 0 means missing.
        bbox: ``(4,)`` float32 ``(x0, y0, x1, y1)`` in pixels, or ``None``. When ``None`` it is
            the box of the points with ``conf > 0``.
        track_id: identity across the frames of a video, or ``None``.
        score: the detector's person score in ``[0, 1]``, or ``None``.
        points3d: the same points in 3D (layout ``layout``, metres, a frame of the source's;
            see :mod:`smplify.keypoints.points3d`), or ``None``.
        mask: the pixels where this person is visible, or ``None``.
        height: the person's standing height in metres when known (the fit then sizes the body
            to it, which fixes their depth), or ``None``.

    NaN or infinite coordinates and out-of-range confidences are cleaned on construction: a
    non-finite point gets confidence 0 (and coordinates 0), confidences are clipped to [0, 1].
    """

    layout: str
    xy: np.ndarray
    conf: np.ndarray
    bbox: np.ndarray | None = None
    track_id: int | None = None
    score: float | None = None
    points3d: Keypoints3D | None = None
    mask: PersonMask | None = None
    height: float | None = None

    def __post_init__(self) -> None:
        lay = get_layout(self.layout)
        xy, conf = clean_points(self.xy, self.conf, lay, "Keypoints2D.xy", 2)
        object.__setattr__(self, "layout", lay.name)
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "conf", conf)
        if self.bbox is None:
            box = self.visible_box()
        else:
            box = np.asarray(self.bbox, dtype=np.float32).reshape(4)
        if box is not None:
            box.setflags(write=False)
        object.__setattr__(self, "bbox", box)
        if self.points3d is not None:
            if not isinstance(self.points3d, Keypoints3D):
                raise ShapeError(f"Keypoints2D.points3d must be a Keypoints3D, got {type(self.points3d).__name__}")
            if self.points3d.layout != lay.name:
                object.__setattr__(self, "points3d", self.points3d.to_layout(lay.name))
        if self.mask is not None and not isinstance(self.mask, PersonMask):
            raise ShapeError(f"Keypoints2D.mask must be a PersonMask, got {type(self.mask).__name__}")
        if self.height is not None:
            h = float(self.height)
            if not 0.4 <= h <= 2.7:
                raise ConfigError(f"a person's height {self.height!r} must be in metres, between 0.4 and 2.7")
            object.__setattr__(self, "height", h)

    @property
    def num_visible(self) -> int:
        """Number of points with ``conf > 0``."""
        return int((self.conf > 0).sum())

    def visible_box(self, min_conf: float = 0.0) -> np.ndarray | None:
        """``(4,)`` ``(x0, y0, x1, y1)`` box of the points with ``conf > min_conf``, or ``None``."""
        vis = self.conf > min_conf
        if not vis.any():
            return None
        p = self.xy[vis]
        return np.array([p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()], np.float32)

    def to_layout(self, layout: str) -> "Keypoints2D":
        """The same person in another layout, matched by joint name (see :func:`~smplify.keypoints.convert.convert_layout`)."""
        from smplify.keypoints.convert import convert_layout

        xy, conf = convert_layout(self.xy, self.conf, self.layout, layout)
        p3 = None if self.points3d is None else self.points3d.to_layout(layout)
        return dataclasses.replace(self, layout=get_layout(layout).name, xy=xy, conf=conf, points3d=p3)

    def with_track_id(self, track_id: int | None) -> "Keypoints2D":
        return dataclasses.replace(self, track_id=track_id)

    def with_points3d(self, points3d: Keypoints3D | None) -> "Keypoints2D":
        """The same person carrying ``points3d`` (converted to this layout by joint name)."""
        return dataclasses.replace(self, points3d=points3d)

    def with_mask(self, mask: PersonMask | None) -> "Keypoints2D":
        return dataclasses.replace(self, mask=mask)

    def with_height(self, height: float | None) -> "Keypoints2D":
        """The same person with a known standing height (metres), or none."""
        return dataclasses.replace(self, height=height)

    def to_dict(self) -> dict:
        """JSON-ready dict (lists of floats) of the 2D points; ``points3d`` and ``mask`` are not in
        it (``points3d.to_dict()`` gives the 3D points, the io layer writes masks as PNG)."""
        return {
            "layout": self.layout,
            "joints": list(get_layout(self.layout).joints),
            "xy": self.xy.round(3).tolist(),
            "conf": self.conf.round(4).tolist(),
            "bbox": None if self.bbox is None else self.bbox.round(2).tolist(),
            "track_id": self.track_id,
            "score": self.score,
        }
