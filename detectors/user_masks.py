"""Users' own person masks: binary or label PNGs, one per image or one per person.

``source`` is a file (the mask of the one image being fitted) or a folder, where image
``photo.jpg`` takes

- ``photo.png`` or ``photo_mask.png``: one mask for the whole image, or
- ``photo_0.png``, ``photo_1.png``, ... (or ``photo_mask_0.png``, ...): one mask per person.

A mask is read as a label image: 0 (black) is background, and every other value (grey level,
palette index or colour) is one region. One region in a mask of the whole image shows everyone:
with several people it is split between them, each pixel to the person whose skeleton is
nearest. Regions go to the people by their keypoints: each region to the person with the
largest share of their visible points inside it (Hungarian assignment); a region holding none
of anyone's points is left out.

A mask that cannot be used (missing for this image, wrong size, empty, undecodable) is no error:
:func:`read_user_masks` returns no masks and one line that says which file and why, and the fit
goes on without masks.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from smplify.keypoints import Keypoints2D, PersonMask, get_layout

__all__ = ["UserMasks", "read_user_masks", "attach_user_masks", "mask_files", "decode_mask", "split_regions"]


@dataclasses.dataclass(frozen=True)
class UserMasks:
    """One mask per person (``None`` where a person got none), or all ``None`` with a ``warning``."""

    masks: list
    warning: str | None = None


def mask_files(source: str | os.PathLike, image_path: str | os.PathLike | None) -> list[Path]:
    """The mask files for an image: ``[file]``, ``[whole-image mask]`` or the per-person ones."""
    src = Path(source)
    if src.is_file():
        return [src]
    if not src.is_dir() or image_path is None:
        return []
    stem = Path(image_path).stem
    for name in (f"{stem}.png", f"{stem}_mask.png"):
        if (src / name).is_file():
            return [src / name]
    for pattern in (f"{stem}_{{}}.png", f"{stem}_mask_{{}}.png"):
        files = []
        while (src / pattern.format(len(files))).is_file():
            files.append(src / pattern.format(len(files)))
        if files:
            return files
    return []


def decode_mask(path: Path) -> np.ndarray:
    """``(H, W)`` int32 labels of a mask file: 0 background, 1..N regions (by value or colour).

    Raises:
        ValueError: the file cannot be decoded as an image.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("P", "L", "I", "I;16", "1"):
                raw = np.asarray(im if im.mode != "1" else im.convert("L"))
            elif im.mode in ("LA", "RGBA", "PA") and np.asarray(im.getchannel("A")).min() < 255:
                raw = np.asarray(im.getchannel("A"))
            else:
                rgb = np.asarray(im.convert("RGB")).astype(np.int64)
                raw = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    except (UnidentifiedImageError, OSError, SyntaxError) as e:
        raise ValueError(str(e) or type(e).__name__) from None
    values = np.unique(raw)
    values = values[values != 0]
    labels = np.zeros(raw.shape, np.int32)
    for i, v in enumerate(values):
        labels[raw == v] = i + 1
    return labels


def _visible_points(person: Keypoints2D, min_conf: float = 0.3) -> np.ndarray:
    return np.round(person.xy[person.conf > min_conf] - 0.5).astype(int)  # pixel indices


def _share_inside(region: np.ndarray, person: Keypoints2D) -> float:
    pts = _visible_points(person)
    if len(pts) == 0:
        return 0.0
    h, w = region.shape
    ok = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    return float(region[pts[ok, 1], pts[ok, 0]].sum()) / len(pts)


def split_regions(region: np.ndarray, people: list[Keypoints2D]) -> list[np.ndarray]:
    """Split one ``(H, W)`` bool region between people: each pixel to the nearest skeleton."""
    import cv2

    h, w = region.shape
    dists = []
    for p in people:
        canvas = np.full((h, w), 255, np.uint8)
        lay = get_layout(p.layout)
        ok = p.conf > 0.3
        for ia, ib in lay.edge_indices():
            if ok[ia] and ok[ib]:
                cv2.line(canvas, tuple(int(v) for v in p.xy[ia]), tuple(int(v) for v in p.xy[ib]), 0, 1)
        for k in np.flatnonzero(ok):
            cv2.circle(canvas, tuple(int(v) for v in p.xy[k]), 1, 0, -1)
        dists.append(cv2.distanceTransform(canvas, cv2.DIST_L2, 3))
    owner = np.argmin(np.stack(dists), axis=0)
    return [region & (owner == i) for i in range(len(people))]


def _assign(regions: list[np.ndarray], people: list[Keypoints2D]) -> list[np.ndarray | None]:
    from scipy.optimize import linear_sum_assignment

    out: list[np.ndarray | None] = [None] * len(people)
    if not regions or not people:
        return out
    share = np.array([[_share_inside(r, p) for p in people] for r in regions])
    for r, c in zip(*linear_sum_assignment(-share)):
        if share[r, c] > 0:
            out[c] = regions[r]
    return out


def read_user_masks(source: str | os.PathLike, image_path: str | os.PathLike | None,
                    image_size: tuple[int, int], people: list[Keypoints2D]) -> UserMasks:
    """The user's masks for one image's people (see the module docstring).

    Args:
        source: a mask file or a folder of them.
        image_path: the image's path (its stem names the masks in a folder).
        image_size: ``(H, W)`` of the image in pixels.
        people: the image's people (their keypoints decide who gets which region).
    Returns:
        :class:`UserMasks`: one :class:`~smplify.keypoints.PersonMask` (or ``None``) per person,
        or no masks and a one-line ``warning`` naming the file and what to do.
    """
    none = [None] * len(people)
    files = mask_files(source, image_path)
    if not files:
        what = f"no mask for {Path(image_path).name if image_path else 'this image'} in {str(source)!r}"
        return UserMasks(none, f"{what} (expected <image stem>.png or <image stem>_<person>.png); "
                               f"fitting without a mask")
    regions = []
    for f in files:
        try:
            labels = decode_mask(f)
        except ValueError as e:
            return UserMasks(none, f"cannot decode mask {str(f)!r} ({e}); give a PNG; fitting without a mask")
        if labels.shape != tuple(image_size):
            return UserMasks(none, f"mask {str(f)!r} is {labels.shape[1]}x{labels.shape[0]} px but the image is "
                                   f"{image_size[1]}x{image_size[0]}; give a mask of the image's size; "
                                   f"fitting without a mask")
        if labels.max() == 0:
            return UserMasks(none, f"mask {str(f)!r} is empty (all background); fitting without a mask")
        regions += [labels == v for v in range(1, int(labels.max()) + 1)]
    if len(files) == 1 and len(regions) == 1 and len(people) > 1:
        regions = split_regions(regions[0], people)
    masks = [None if r is None else PersonMask.from_full(r.astype(np.float32), "user")
             for r in _assign(regions, people)]
    return UserMasks(masks, None)


def attach_user_masks(people: list[Keypoints2D], source: str | os.PathLike, image_path: str | os.PathLike | None,
                      image_size: tuple[int, int]) -> tuple[list[Keypoints2D], str | None]:
    """``people`` carrying the user's masks (:func:`read_user_masks`), and its warning line or ``None``.

    When the masks cannot be used the people come back as they were (with any masks they had).
    """
    res = read_user_masks(source, image_path, image_size, people)
    if res.warning is not None:
        return list(people), res.warning
    return [p if m is None else p.with_mask(m) for p, m in zip(people, res.masks)], None
