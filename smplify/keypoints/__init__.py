"""Keypoint layouts, the `Keypoints2D` type (with optional `Keypoints3D` and `PersonMask`) and
conversions between layouts by joint name."""

from smplify.keypoints.convert import convert_layout, layout_mapping
from smplify.keypoints.keypoints2d import Keypoints2D
from smplify.keypoints.layouts import Layout, get_layout, layout_names, register_layout
from smplify.keypoints.person_mask import PersonMask
from smplify.keypoints.points3d import Keypoints3D

__all__ = [
    "Keypoints2D",
    "Keypoints3D",
    "PersonMask",
    "Layout",
    "get_layout",
    "layout_names",
    "register_layout",
    "convert_layout",
    "layout_mapping",
]
