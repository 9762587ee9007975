"""Depth images (PNG16, EXR, NPY) with pinhole intrinsics -> a single-view point cloud.

Pixels are unprojected with kornia (:func:`kornia.geometry.depth.depth_to_3d_v2`) in OpenCV camera
axes (x right, y down, z forward); the camera centre becomes the scan's viewpoint. PNG16 holds
integer depth in ``depth_unit`` (millimetres by default, as Kinect / RealSense / ZED write it);
EXR and NPY hold float depth in metres unless a unit is given. Zero, NaN and infinite pixels are
no measurement.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smplify.camera import Camera
from smplify.errors import InputFileError

__all__ = ["DEPTH_SUFFIXES", "read_depth", "depth_to_points"]

DEPTH_SUFFIXES = (".png", ".exr", ".npy", ".tif", ".tiff")


def _read_exr(path: Path) -> np.ndarray:
    try:
        import OpenEXR  # type: ignore
    except ImportError:
        raise InputFileError(f"{path}: reading EXR depth needs the OpenEXR package "
                             "(pip install 'smplify[exr]'); or save the depth as 16-bit PNG or NPY") from None
    try:
        with OpenEXR.File(str(path)) as f:
            ch = f.channels()
            for name in ("Z", "Y", "R", "depth", "RGB", "RGBA"):
                if name in ch:
                    d = np.asarray(ch[name].pixels, np.float32)
                    return d[..., 0] if d.ndim == 3 else d
            d = np.asarray(next(iter(ch.values())).pixels, np.float32)
            return d[..., 0] if d.ndim == 3 else d
    except (OSError, RuntimeError, StopIteration) as e:
        raise InputFileError(f"{path}: not a readable EXR depth image ({e})") from None


def read_depth(path: str | Path, depth_unit: float | None = None) -> np.ndarray:
    """``(H, W)`` float32 depth in metres (0 = no measurement).

    Args:
        depth_unit: metres per stored unit; default 0.001 for integer images, 1 for float ones.
    Raises:
        InputFileError: unreadable, or not one channel of depth.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".exr":
        d = _read_exr(path)
    elif suffix == ".npy":
        try:
            d = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise InputFileError(f"{path}: not a readable .npy file ({e})") from None
    else:
        import cv2

        d = cv2.imread(str(path), cv2.IMREAD_ANYDEPTH | cv2.IMREAD_UNCHANGED)
        if d is None:
            raise InputFileError(f"{path}: not a readable image")
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[..., 0]
    if d.ndim != 2:
        raise InputFileError(f"{path}: a depth image has one channel, this one has shape {d.shape}; "
                             "save the depth alone as 16-bit PNG, EXR or NPY")
    if d.dtype == np.uint8:
        raise InputFileError(f"{path}: an 8-bit image holds no usable depth; save the depth as 16-bit "
                             "PNG (millimetres), EXR or NPY (metres)")
    unit = depth_unit if depth_unit is not None else (0.001 if d.dtype.kind in "ui" else 1.0)
    d = d.astype(np.float32) * np.float32(unit)
    d[~np.isfinite(d) | (d <= 0)] = 0.0
    return d


def depth_to_points(depth: np.ndarray, camera: Camera, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Unproject valid pixels: ``(points (N, 3) metres, OpenCV camera axes; pixel_index (N,))``.

    Args:
        depth: ``(H, W)`` metres, 0 = none. camera: its intrinsics (image size must match).
        stride: keep every ``stride``-th row and column (1 = all).
    """
    import torch
    from kornia.geometry.depth import depth_to_3d_v2

    H, W = depth.shape
    if (camera.width, camera.height) != (W, H):
        raise InputFileError(f"the intrinsics are for a {camera.width}x{camera.height} image but the "
                             f"depth image is {W}x{H}; give the intrinsics of the depth camera")
    # kornia's pixel grid puts pixel centres at integers; ours are at +0.5 (smplify.camera)
    K = torch.tensor(camera.K(), dtype=torch.float64)
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    xyz = depth_to_3d_v2(torch.from_numpy(depth.astype(np.float64))[None], K[None])[0].numpy()  # (H, W, 3)
    valid = depth > 0
    if stride > 1:
        keep = np.zeros_like(valid)
        keep[::stride, ::stride] = True
        valid &= keep
    idx = np.flatnonzero(valid.ravel())
    return xyz.reshape(-1, 3)[idx], idx
