"""Bilinear sampling of images and textures at arbitrary points (through OpenCV's remap).

Pixel convention of :mod:`smplify.camera`: pixel ``(col, row)`` covers ``[col, col + 1) x [row, row + 1)``,
its centre at half-integers. Texture coordinates are glTF's: ``(0, 0)`` is the top-left corner.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["sample_image", "sample_texture"]


def sample_image(image: np.ndarray, xy: np.ndarray, *, wrap: bool = False) -> np.ndarray:
    """Bilinear samples of ``image`` at pixel positions ``xy``.

    Args:
        image: ``(H, W, C)`` uint8 or float32.
        xy: ``(P, 2)`` pixel coordinates (x right, y down; pixel centres at half-integers).
        wrap: repeat the image outside its edges (else the edge pixels are repeated).
    Returns:
        ``(P, C)`` float32 in the image's units.
    """
    xy = np.asarray(xy, np.float32)
    if len(xy) == 0:
        return np.zeros((0, image.shape[2]), np.float32)
    mx = np.ascontiguousarray(xy[:, 0] - 0.5).reshape(-1, 1)
    my = np.ascontiguousarray(xy[:, 1] - 0.5).reshape(-1, 1)
    src = image if image.dtype in (np.uint8, np.float32) else image.astype(np.float32)
    # remap maps are limited to 32767 rows; a column of points keeps the width at 1.
    out = [cv2.remap(src, mx[s:s + 32000], my[s:s + 32000], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_WRAP if wrap else cv2.BORDER_REPLICATE)
           for s in range(0, len(mx), 32000)]
    res = np.concatenate(out).reshape(len(xy), -1)
    return res.astype(np.float32)


def sample_texture(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear, repeating samples of a ``(Ht, Wt, 3)`` uint8 texture at ``(P, 2)`` glTF ``uv``.

    Returns:
        ``(P, 3)`` float32 in [0, 1] (the stored, sRGB-encoded values).
    """
    h, w = texture.shape[:2]
    uv = np.asarray(uv, np.float64) % 1.0
    return sample_image(texture, np.stack([uv[:, 0] * w, uv[:, 1] * h], 1), wrap=True) / 255.0
