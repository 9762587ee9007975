"""Rotated square regions of interest: from alignment points, to affine crops, and back.

Pixel convention everywhere (as in :class:`smplify.keypoints.Keypoints2D`): x right, y down, (0, 0)
the top-left corner of the top-left pixel, so pixel ``(i, j)`` covers ``[j, j+1) x [i, i+1)``.
A crop of ``N x N`` pixels maps the ROI's corners to the crop's corners; the ROI is rotated by
``rotation`` radians (positive turns the crop's "up" clockwise on the image, y being down).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

__all__ = ["Roi", "roi_from_alignment", "hand_roi", "crop", "crop_to_image", "image_to_crop",
           "world_to_camera_axes"]


@dataclasses.dataclass(frozen=True)
class Roi:
    """A square region: centre ``(cx, cy)`` and side ``size`` in image pixels, ``rotation`` in rad."""

    cx: float
    cy: float
    size: float
    rotation: float = 0.0

    def linear(self, n: int) -> np.ndarray:
        """``(2, 2)`` map from crop pixels (of an ``n``-pixel crop) to image pixels."""
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        return np.array([[c, -s], [s, c]]) * (self.size / n)

    def corners(self) -> np.ndarray:
        """``(4, 2)`` image-pixel corners: top-left, top-right, bottom-right, bottom-left (crop frame)."""
        uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
        return crop_to_image(uv, self, 1)


def _normalize_angle(a: float) -> float:
    return a - 2 * math.pi * math.floor((a + math.pi) / (2 * math.pi))


def roi_from_alignment(center: np.ndarray, scale_point: np.ndarray, *, expand: float = 1.25,
                       target_angle: float = math.pi / 2) -> Roi:
    """The body ROI from two alignment points, in image pixels (mediapipe's pose ROI).

    ``center`` is the ROI centre (BlazePose: the mid-hip point) and the distance to
    ``scale_point`` is half the ROI's side before ``expand``; the rotation turns the direction
    centre -> scale point to ``target_angle`` (90 degrees = up in the crop).
    """
    dx, dy = float(scale_point[0] - center[0]), float(scale_point[1] - center[1])
    size = 2.0 * math.hypot(dx, dy) * expand
    rot = _normalize_angle(target_angle - math.atan2(-dy, dx))
    return Roi(float(center[0]), float(center[1]), size, rot)


def hand_roi(wrist: np.ndarray, index: np.ndarray, pinky: np.ndarray, *, expand: float = 2.7,
             shift_y: float = -0.1) -> Roi:
    """The hand ROI from a body model's wrist, index and pinky knuckle points (image pixels).

    The hand's middle knuckle is estimated as ``(2 index + pinky) / 3``; the crop points from the
    wrist to it (fingers up), is twice that distance wide before ``expand`` and is shifted by
    ``shift_y`` of its side along its own up/down axis (negative = towards the fingers), as
    mediapipe's hand-from-pose ROI does.
    """
    wrist = np.asarray(wrist, float)
    middle = (2.0 * np.asarray(index, float) + np.asarray(pinky, float)) / 3.0
    base = roi_from_alignment(wrist, middle, expand=1.0)
    base = Roi(float(middle[0]), float(middle[1]), base.size, base.rotation)
    c, s = math.cos(base.rotation), math.sin(base.rotation)
    shift = np.array([-s, c]) * (shift_y * base.size)  # R(rotation) @ (0, shift_y * size)
    return Roi(base.cx + shift[0], base.cy + shift[1], base.size * expand, base.rotation)


def crop_to_image(uv: np.ndarray, roi: Roi, n: int) -> np.ndarray:
    """Crop pixel coordinates ``(..., 2)`` of an ``n``-pixel crop -> image pixels ``(..., 2)``."""
    uv = np.asarray(uv, float)
    return (uv - n / 2.0) @ roi.linear(n).T + np.array([roi.cx, roi.cy])


def image_to_crop(xy: np.ndarray, roi: Roi, n: int) -> np.ndarray:
    """Image pixel coordinates ``(..., 2)`` -> crop pixels of an ``n``-pixel crop ``(..., 2)``."""
    xy = np.asarray(xy, float)
    return (xy - np.array([roi.cx, roi.cy])) @ np.linalg.inv(roi.linear(n)).T + n / 2.0


def crop(image: np.ndarray, roi: Roi, n: int, *, border: str = "replicate") -> np.ndarray:
    """The ``(n, n, C)`` crop of ``image`` inside ``roi``, bilinear.

    As mediapipe's ImageToTensorCalculator does (and so as the BlazePose models were trained),
    the ROI's corner coordinates are used as OpenCV pixel-index coordinates: crop pixel index
    ``u`` samples image pixel index ``crop_to_image(u)``. Against the corner-origin convention of
    :func:`crop_to_image` this is a half-pixel shift, which the models expect: matching it
    brings the landmarks 1-8 px closer to mediapipe's own on 720p images.

    ``border``: ``"replicate"`` repeats the edge pixels outside the image, ``"zero"`` fills 0.
    """
    lin = roi.linear(n)
    t = np.array([roi.cx, roi.cy]) - lin @ np.array([n / 2.0, n / 2.0])
    m = np.hstack([lin, t[:, None]]).astype(np.float64)
    mode = cv2.BORDER_REPLICATE if border == "replicate" else cv2.BORDER_CONSTANT
    return cv2.warpAffine(image, m, (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=mode, borderValue=0)


def world_to_camera_axes(world: np.ndarray, rotation: float) -> np.ndarray:
    """World landmarks ``(K, 3)`` from the crop's axes to the image's, in metres.

    The landmark model predicts them in the upright crop; as mediapipe's
    WorldLandmarkProjectionCalculator does, x and y are turned by the ROI's rotation (the same
    turn :func:`crop_to_image` applies to pixels), z is kept.
    """
    c, s = math.cos(rotation), math.sin(rotation)
    out = np.asarray(world, np.float32).copy()
    out[:, 0] = c * world[:, 0] - s * world[:, 1]
    out[:, 1] = s * world[:, 0] + c * world[:, 1]
    return out
