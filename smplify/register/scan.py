"""The scan a registration fits: points in metres, +y up, with what is known about them.

Every reader of :mod:`smplify.register.inputs` returns a :class:`Scan` in the *registration
frame*: the input's coordinates times :attr:`Scan.scale_to_m` (metres), turned by
:attr:`Scan.rotation` so that the person's up is ``+y`` (the model frame's up, see
:mod:`smplify.body.base`). :attr:`Scan.input_from_scan` maps registration-frame points back to the
input file's own coordinates and units, so outputs can be written where the scan is.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Scan"]


@dataclasses.dataclass
class Scan:
    """One scan, mesh or point cloud, in the registration frame (metres, +y up).

    Attributes:
        points: ``(N, 3)`` float64 points (a mesh's vertices), metres.
        faces: ``(F, 3)`` int64 triangles when the input is a mesh, else ``None``.
        normals: ``(N, 3)`` unit normals (outward), or ``None`` when unknown.
        colors: ``(N, 3)`` float32 RGB in [0, 1], or ``None``.
        viewpoint: ``(3,)`` the sensor position of a single-view scan (a depth image), metres,
            or ``None`` for a scan seen from all around.
        source: where it came from (a path, or ``"array"``).
        units: the input's unit (``"m"``, ``"cm"``, ``"mm"``) and whether it was given or detected.
        up: the input's up axis (``"+y"``, ``"-z"``, ... or ``"pca"``) and how it was found.
        scale_to_m: input units -> metres.
        rotation: ``(3, 3)`` input axes -> registration frame (applied after scaling).
        warnings: things the reader noticed and repaired (NaN points dropped, ...).
    """

    points: np.ndarray
    faces: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    viewpoint: np.ndarray | None = None
    source: str = "array"
    units: str = "m (given)"
    up: str = "+y (given)"
    scale_to_m: float = 1.0
    rotation: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    warnings: list = dataclasses.field(default_factory=list)

    @property
    def is_mesh(self) -> bool:
        return self.faces is not None and len(self.faces) > 0

    @property
    def input_from_scan(self) -> np.ndarray:
        """``(4, 4)`` registration frame (metres) -> the input file's coordinates and units."""
        T = np.eye(4)
        T[:3, :3] = self.rotation.T / self.scale_to_m
        return T

    def to_input(self, points: np.ndarray) -> np.ndarray:
        """``(..., 3)`` registration-frame points -> input coordinates and units."""
        return (np.asarray(points, np.float64) @ self.rotation) / self.scale_to_m

    def height(self) -> float:
        """Extent along +y, metres."""
        return float(np.ptp(self.points[:, 1])) if len(self.points) else 0.0
