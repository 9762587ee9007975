"""The Python API: :func:`fit_image` (image -> FitResult) and :func:`fit_keypoints`.

>>> import smplify                                          # doctest: +SKIP
>>> result = smplify.fit_image("photo.jpg")                 # doctest: +SKIP
>>> result.people[0].keypoints3d_coco17                     # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from smplify.camera import Camera, resolve_camera
from smplify.errors import ConfigError, InputFileError, KeypointFormatError
from smplify.fitting.config import FitConfig
from smplify.fitting.result import FitResult
from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["fit_image", "fit_keypoints", "load_keypoints_file", "keypoint_reader", "with_heights"]

_KEYPOINT_SUFFIXES = frozenset({".json", ".csv", ".npy"})


def _body(model):
    if isinstance(model, str):
        from smplify.body.registry import load_body_model

        return load_body_model(model), model
    return model, getattr(model, "name", "custom")


def with_heights(people: Sequence[Keypoints2D], heights) -> list[Keypoints2D]:
    """``people`` with their standing heights (metres) set: ``heights`` one value (or ``None``)
    per person, in order, or ``None`` to leave them as they are.

    Raises:
        ConfigError: not one height per person, or a height outside 0.4-2.7 m.
    """
    people = list(people)
    if heights is None:
        return people
    heights = list(heights)
    if len(heights) != len(people):
        raise ConfigError(f"heights: {len(heights)} values for {len(people)} people; give one per person "
                          "(None where unknown), in the order of the people")
    return [kp if h is None else kp.with_height(h) for kp, h in zip(people, heights)]


def fit_keypoints(people: Sequence[Keypoints2D], camera: Camera, *, model="anny",
                  config: FitConfig | None = None, image_path: str | None = None,
                  heights: Sequence[float | None] | None = None) -> FitResult:
    """Fit a body to each person's 2D keypoints.

    Args:
        people: one :class:`Keypoints2D` per person (pixels; any registered layout).
        camera: the image's intrinsics (OpenCV pinhole).
        model: a body spec (``"anny"``, ``"smpl:PATH"``, ...) or a built
            :class:`~smplify.body.base.BodyModel`.
        config: :class:`~smplify.fitting.config.FitConfig` (defaults when ``None``).
        image_path: recorded in the result.
        heights: each person's standing height in metres, in order (``None`` where unknown), as
            :attr:`Keypoints2D.height` gives it per person: the body is sized to it, and its
            depth follows (see ``quality.depth_sd_m``).
    Returns:
        :class:`FitResult`; a person with too few usable keypoints has ``ok=False``.
    """
    from smplify.fitting.fitter import fit_people

    body, spec = _body(model)
    return fit_people(body, with_heights(people, heights), camera, config, model_spec=spec, image_path=image_path)


def keypoint_reader(path: str | os.PathLike, layout: str | None = None):
    """The :class:`~smplify.detectors.base.Detector` that reads a keypoint file or folder (no model runs).

    Build it once and pass it as ``reader=`` to :func:`load_keypoints_file` for many images: the
    file is parsed once. ``.json`` files are OpenPose or COCO (recognised by content), ``.csv`` /
    ``.npy`` are plain ``x, y, conf`` rows and need ``layout``; see :mod:`smplify.detectors.registry`.

    Raises:
        InputFileError: ``path`` does not exist.
        KeypointFormatError: not a keypoint file, or a folder of unknown format.
        ConfigError: CSV/NPY rows without ``layout``.
        LayoutError: an unknown ``layout`` name.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"keypoint file {str(p)!r} does not exist; check the --keypoints path")
    from smplify.detectors.registry import create_detector

    lay = get_layout(layout).name if layout else None
    kinds = {q.suffix.lower() for q in p.iterdir() if q.is_file()} if p.is_dir() else {p.suffix.lower()}
    if not p.is_dir() and not kinds & _KEYPOINT_SUFFIXES:
        raise KeypointFormatError(f"--keypoints {str(p)!r} is not a keypoint file; give OpenPose/COCO .json, "
                                  "or .csv/.npy rows of x,y,conf with --layout NAME")
    if lay is None and kinds & {".csv", ".npy"} and ".json" not in kinds:
        raise ConfigError(f"{str(p)!r} holds plain x,y,conf rows; say which joints they are with --layout NAME "
                          "(coco17, body25, blazepose33, wholebody133, h36m17, ...)")
    try:
        return create_detector(str(p), layout=lay)
    except ConfigError:
        if not p.is_dir():
            raise
        raise KeypointFormatError(f"cannot tell the keypoint format of folder {str(p)!r}; it should hold "
                                  "OpenPose <image stem>_keypoints.json files, or <image stem>.csv/.npy files "
                                  "with --layout NAME") from None


def load_keypoints_file(path: str | os.PathLike, layout: str | None, image_path: str | None, *,
                        reader=None) -> list[Keypoints2D]:
    """Read the people of one image from an annotation / keypoint file (no detector runs).

    ``.json`` files are OpenPose or COCO (recognised by content), ``.csv`` / ``.npy`` are plain
    ``x, y, conf`` rows and need ``layout``; see :func:`keypoint_reader` (``reader``: one built
    before, reused across images).
    """
    det = reader if reader is not None else keypoint_reader(path, layout)
    people = det.detect(None, image_path=image_path)
    if layout is not None:
        lay = get_layout(layout).name
        people = [k if k.layout == lay else k.to_layout(lay) for k in people]
    return people


def _attach_points3d(people: list[Keypoints2D], source, image_path: str | None) -> list[Keypoints2D]:
    """``people`` carrying the 3D points that ``source`` (a file path or a read file) holds for
    ``image_path`` (all of them untouched when it holds none)."""
    from smplify.detectors.keypoints3d_file import Keypoints3DFile, attach_points3d, read_keypoints3d

    f = source if isinstance(source, Keypoints3DFile) else read_keypoints3d(
        source, layout=people[0].layout, frame="camera_axes")
    # an NPY file of one image has no names: its first entry is this image's
    entries = f.for_image(image_path, index=0 if image_path is None or f.path.suffix.lower() == ".npy" else None)
    return attach_points3d(list(people), entries) if entries else list(people)


def fit_image(image_or_path, *, keypoints=None, layout: str | None = None, detector: str = "blazepose",
              model="anny", camera: Camera | None = None, focal: float | None = None,
              fov: float | None = None, intrinsics: str | None = None,
              config: FitConfig | None = None, heights: Sequence[float | None] | None = None,
              points3d=None) -> FitResult:
    """Fit bodies to the people in a photo.

    Args:
        image_or_path: a path or an ``(H, W, 3)`` uint8 BGR array.
        keypoints: people given instead of detecting them: a list of :class:`Keypoints2D`, or the
            path of a keypoint file (OpenPose / COCO JSON, CSV, NPY; see ``layout``).
        layout: the layout of a CSV/NPY keypoint file (``coco17``, ``body25``, ``blazepose33``,
            ``wholebody133``, ``h36m17``, ...).
        detector: detector spec when ``keypoints`` is ``None`` (see ``smplify detectors``).
        model: body spec or model.
        camera, focal, fov, intrinsics: intrinsics, in order of trust user > EXIF > default FOV
            (see :func:`smplify.camera.resolve_camera`); at most one of them.
        config: fitter settings.
        heights: the people's standing heights in metres, in the order they are detected or
            given (largest first for a detector; ``None`` where unknown); see :func:`fit_keypoints`.
        points3d: the people's own 3D keypoints, a cue for their limbs' depth (the
            ``bone_directions`` term): the path of a 3D keypoint file (a lifter's output, see
            :mod:`smplify.detectors.keypoints3d_file`; NPY files are read as ``camera_axes`` metres
            in the 2D people's layout) or a read :class:`~smplify.detectors.keypoints3d_file.Keypoints3DFile`.
            Its entries for this image replace the detector's own 3D points.
    Returns:
        :class:`FitResult` (``timings`` includes ``"detect"`` when a detector ran).
    """
    import time

    image_path = None
    img = None
    if isinstance(image_or_path, (str, os.PathLike)):
        image_path = str(image_or_path)
        from smplify.util.images import read_image

        img = read_image(image_path)
    elif isinstance(image_or_path, np.ndarray):
        img = image_or_path
        if img.ndim != 3 or img.shape[2] != 3:
            raise InputFileError(f"image array has shape {img.shape}, expected (H, W, 3) uint8 BGR")
    else:
        raise ConfigError(f"fit_image needs a path or an (H, W, 3) array, got {type(image_or_path).__name__}")
    H, W = img.shape[:2]
    cam, _source = resolve_camera(W, H, camera=camera, focal=focal, fov=fov, intrinsics=intrinsics,
                                  image=image_path)
    t0 = time.perf_counter()
    if keypoints is None:
        from smplify.detectors.registry import create_detector

        people = create_detector(detector).detect(img, image_path=image_path)
    elif isinstance(keypoints, (str, os.PathLike)):
        people = load_keypoints_file(keypoints, layout, image_path)
    else:
        people = list(keypoints)
    t_detect = time.perf_counter() - t0
    if points3d is not None and people:
        people = _attach_points3d(people, points3d, image_path)
    res = fit_keypoints(people, cam, model=model, config=config, image_path=image_path, heights=heights)
    res.timings["detect"] = t_detect
    return dataclasses.replace(res, camera_source=_source)
