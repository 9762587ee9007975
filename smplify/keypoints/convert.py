"""Conversions between keypoint layouts, by joint name.

A joint present in both layouts is copied. A few joints that some layouts define as midpoints
are derived when the source lacks them (OpenPose's ``neck`` and ``mid_hip``, H36M's ``pelvis``
and ``thorax``): their confidence is the smaller of the two parents'. Everything else in the
target that the source does not have gets confidence 0.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from smplify.keypoints.layouts import get_layout

__all__ = ["convert_layout", "layout_mapping", "DERIVED_JOINTS"]

# name -> the two joints whose midpoint defines it, where a layout lacks it.
DERIVED_JOINTS: dict[str, tuple[str, str]] = {
    "neck": ("left_shoulder", "right_shoulder"),
    "thorax": ("left_shoulder", "right_shoulder"),
    "mid_hip": ("left_hip", "right_hip"),
    "pelvis": ("left_hip", "right_hip"),
}


@lru_cache(maxsize=None)
def layout_mapping(src: str, dst: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index tables that turn ``src`` keypoints into ``dst`` keypoints.

    Returns:
        ``(ia, ib, valid)``, each ``(K_dst,)``: target joint k is the mean of source joints
        ``ia[k]`` and ``ib[k]`` (equal for a direct copy) when ``valid[k]``.
    """
    s, d = get_layout(src), get_layout(dst)
    si = {j: i for i, j in enumerate(s.joints)}
    ia = np.zeros(len(d), np.int64)
    ib = np.zeros(len(d), np.int64)
    valid = np.zeros(len(d), bool)
    for k, name in enumerate(d.joints):
        if name in si:
            ia[k] = ib[k] = si[name]
            valid[k] = True
        elif name in DERIVED_JOINTS and all(p in si for p in DERIVED_JOINTS[name]):
            a, b = DERIVED_JOINTS[name]
            ia[k], ib[k] = si[a], si[b]
            valid[k] = True
    for arr in (ia, ib, valid):
        arr.setflags(write=False)
    return ia, ib, valid


def convert_layout(xy: np.ndarray, conf: np.ndarray, src: str, dst: str) -> tuple[np.ndarray, np.ndarray]:
    """Convert keypoints from layout ``src`` to layout ``dst`` by joint name.

    Args:
        xy: ``(..., K_src, D)`` coordinates (pixels for 2D, metres for 3D).
        conf: ``(..., K_src)`` confidences in [0, 1].
    Returns:
        ``(xy, conf)`` of shapes ``(..., K_dst, D)`` and ``(..., K_dst)``; missing joints have
        confidence 0 and coordinates 0.

    >>> import numpy as np
    >>> xy = np.zeros((17, 2), np.float32); xy[5] = (10, 0); xy[6] = (20, 0)
    >>> out, c = convert_layout(xy, np.ones(17, np.float32), "coco17", "body25")
    >>> out[1].tolist(), float(c[1])   # neck = mid-shoulders
    ([15.0, 0.0], 1.0)
    """
    ia, ib, valid = layout_mapping(get_layout(src).name, get_layout(dst).name)
    xy = np.asarray(xy)
    conf = np.asarray(conf)
    out = 0.5 * (xy[..., ia, :] + xy[..., ib, :])
    c = np.minimum(conf[..., ia], conf[..., ib]) * valid
    out = np.where(valid[:, None], out, 0.0).astype(xy.dtype if xy.dtype.kind == "f" else np.float32)
    return out, c.astype(np.float32)
