"""Draw keypoint skeletons on an image (for checking detections by eye).

Edges come from each person's layout. Colours (BGR): the person's left side orange, right side
blue, the midline green; points are white-rimmed dots; the person box is a thin grey rectangle
with the person's rank (0 = largest) and track id.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["draw_keypoints", "LEFT_COLOR", "RIGHT_COLOR", "CENTER_COLOR"]

LEFT_COLOR = (0, 140, 255)     # orange (BGR)
RIGHT_COLOR = (255, 120, 0)    # blue
CENTER_COLOR = (60, 200, 60)   # green


def _side(joint: str) -> int:
    return 1 if joint.startswith("left_") else (-1 if joint.startswith("right_") else 0)


_FINGERS = ("thumb", "index", "middle", "ring", "pinky", "hand_root")


def _is_detail(joint: str) -> bool:
    """Face and finger points, drawn thinner and smaller."""
    return joint.startswith(("face", "mp_face")) or any(f in joint for f in _FINGERS) and "knuckle" not in joint


def _edge_color(a: str, b: str) -> tuple[int, int, int]:
    s = _side(a) + _side(b)
    return LEFT_COLOR if s > 0 else (RIGHT_COLOR if s < 0 else CENTER_COLOR)


def draw_keypoints(image: np.ndarray, people: Sequence[Keypoints2D], *, min_conf: float = 0.0,
                   thickness: int | None = None, boxes: bool = True) -> np.ndarray:
    """A copy of ``image`` with every person's skeleton drawn.

    Args:
        image: ``(H, W, 3)`` uint8 BGR.
        people: keypoints in pixels (any layouts).
        min_conf: points with ``conf <= min_conf`` (and their edges) are not drawn.
        thickness: line width in pixels (default: scaled to the image size).
        boxes: draw each person's bounding box and rank.
    Returns:
        ``(H, W, 3)`` uint8 BGR.
    """
    import cv2

    out = np.ascontiguousarray(image.copy())
    h, w = out.shape[:2]
    t = thickness or max(1, int(round(max(h, w) / 400)))
    r = max(2, t + 1)
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px
    scale = 1 << shift

    def pt(p):
        # Keypoints2D pixels have their origin at the pixel corner; OpenCV draws at pixel centres.
        return (int(round((float(p[0]) - 0.5) * scale)), int(round((float(p[1]) - 0.5) * scale)))

    for rank, person in enumerate(people):
        lay = get_layout(person.layout)
        ok = person.conf > min_conf
        if boxes and person.bbox is not None:
            x0, y0, x1, y1 = (float(v) for v in person.bbox)
            cv2.rectangle(out, pt((x0, y0)), pt((x1, y1)), (160, 160, 160), 1, cv2.LINE_AA, shift)
            label = str(rank) if person.track_id is None else f"{rank} id{person.track_id}"
            cv2.putText(out, label, (int(x0) + 2, max(int(y0) - 4, 12)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4 * t + 0.2, (255, 255, 255), max(1, t // 2), cv2.LINE_AA)
        for (ia, ib), (ja, jb) in zip(lay.edge_indices(), lay.edges):
            if ok[ia] and ok[ib]:
                lw = max(1, t // 2) if _is_detail(ja) else t
                cv2.line(out, pt(person.xy[ia]), pt(person.xy[ib]), _edge_color(ja, jb), lw, cv2.LINE_AA, shift)
        for k, joint in enumerate(lay.joints):
            if not ok[k] or joint.startswith("mp_face"):  # the 468-point mesh: its contours only
                continue
            rr = max(1, r // 2) if _is_detail(joint) else r
            cv2.circle(out, pt(person.xy[k]), rr * scale, (255, 255, 255), -1, cv2.LINE_AA, shift)
            cv2.circle(out, pt(person.xy[k]), max(1, rr - 1) * scale, _edge_color(joint, joint), -1,
                       cv2.LINE_AA, shift)
    return out
