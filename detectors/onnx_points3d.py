"""3D keypoints from a user's top-down ONNX pose model, where the model has a 3D output.

A model provides them through one more output (declared after its 2D outputs) of shape
``(N, K, 3)`` or ``(N, K, 4)`` (x, y, z [, confidence]) per person crop, K = the layout's
points, found by either

- the model's metadata property ``points3d_output`` (the output's name), or
- an output named ``keypoints3d``, ``keypoints_3d`` or ``points3d``.

Metadata ``points3d_frame`` names their frame (``camera``, ``camera_axes`` or ``unknown``, as
:mod:`smplify.keypoints.points3d` defines them; default ``unknown``) and ``points3d_units`` their
unit (``m``, ``cm`` or ``mm``; default ``m``). Without a 4th column the points get the 2D
points' confidences. The points are carried as each person's ``Keypoints2D.points3d``
(``source="onnx"``); the fitter uses them as a cue, never as the 2D keypoints.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.errors import ConfigError
from smplify.keypoints import Keypoints3D
from smplify.keypoints.points3d import FRAMES

__all__ = ["Points3DOutput", "find_points3d_output", "decode_points3d"]

_NAMES = ("keypoints3d", "keypoints_3d", "points3d")
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


@dataclasses.dataclass(frozen=True)
class Points3DOutput:
    """Which output holds the 3D points (``index`` into the outputs), their frame and the factor
    to metres."""

    index: int
    frame: str = "unknown"
    to_metres: float = 1.0


def find_points3d_output(output_names: list[str], metadata: dict, path) -> Points3DOutput | None:
    """The 3D output of a model with these outputs and (lower-cased) metadata, or ``None``."""
    name = metadata.get("points3d_output")
    if name is None:
        name = next((n for n in output_names if n.lower() in _NAMES), None)
        if name is None:
            return None
    if name not in output_names:
        raise ConfigError(f"ONNX model {path}: metadata points3d_output {name!r} is not one of its outputs "
                          f"{output_names}")
    frame = str(metadata.get("points3d_frame", "unknown")).lower()
    if frame not in FRAMES:
        raise ConfigError(f"ONNX model {path}: points3d_frame {frame!r} must be one of {', '.join(FRAMES)}")
    units = str(metadata.get("points3d_units", "m")).lower()
    if units not in _UNITS:
        raise ConfigError(f"ONNX model {path}: points3d_units {units!r} must be one of {', '.join(_UNITS)}")
    return Points3DOutput(output_names.index(name), frame, _UNITS[units])


def decode_points3d(outputs: list[np.ndarray], spec: Points3DOutput, layout: str, conf2d: np.ndarray,
                    path) -> list[Keypoints3D]:
    """One :class:`Keypoints3D` per crop from the model's outputs (``conf2d``: ``(N, K)``)."""
    arr = np.asarray(outputs[spec.index], np.float32)
    n, k = conf2d.shape
    if arr.ndim != 3 or arr.shape[0] != n or arr.shape[1] != k or arr.shape[2] not in (3, 4):
        raise ConfigError(f"ONNX model {path}: its 3D output has shape {list(arr.shape)}, expected "
                          f"({n}, {k}, 3 or 4)")
    conf = arr[:, :, 3] if arr.shape[2] == 4 else conf2d
    return [Keypoints3D(layout, arr[i, :, :3] * spec.to_metres, conf[i], frame=spec.frame, source="onnx")
            for i in range(n)]
