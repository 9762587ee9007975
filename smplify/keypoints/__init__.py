"""Keypoint layouts, the `Keypoints2D` type and conversions between layouts by joint name."""

from smplify.keypoints.convert import convert_layout, layout_mapping
from smplify.keypoints.keypoints2d import Keypoints2D
from smplify.keypoints.layouts import Layout, get_layout, layout_names, register_layout

__all__ = [
    "Keypoints2D",
    "Layout",
    "get_layout",
    "layout_names",
    "register_layout",
    "convert_layout",
    "layout_mapping",
]
