"""Re-export of :mod:`smplify.keypoints.draw` (skeleton drawing lives with the keypoint types)."""

from smplify.keypoints.draw import CENTER_COLOR, LEFT_COLOR, RIGHT_COLOR, draw_keypoints  # noqa: F401

__all__ = ["draw_keypoints", "LEFT_COLOR", "RIGHT_COLOR", "CENTER_COLOR"]
