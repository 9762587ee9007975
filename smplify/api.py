"""The Python API: :func:`fit_image` (image -> FitResult), :func:`fit_images` (many photos,
batched) and :func:`fit_keypoints` (people you already have).

>>> import smplify                                          # doctest: +SKIP
>>> result = smplify.fit_image("photo.jpg")                 # doctest: +SKIP
>>> result.people[0].keypoints3d_coco17                     # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from smplify.errors import ConfigError, InputFileError, KeypointFormatError, NoUsableKeypointsError
from smplify.keypoints import Keypoints2D, get_layout
from smplify.keypoints.ranking import RankingConfig

if TYPE_CHECKING:  # torch-backed: loaded on use, so a photo's detection starts before torch's import
    from smplify.camera import Camera
    from smplify.fitting.config import FitConfig
    from smplify.fitting.result import FitResult

__all__ = ["fit_image", "fit_images", "fit_keypoints", "load_keypoints_file", "keypoint_reader", "people_source",
           "with_heights", "detector_options_for"]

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
    # JSON files name their own layout; load_keypoints_file checks a given one against it.
    try:
        return create_detector(str(p), layout=lay if kinds & {".csv", ".npy"} else None)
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
    before, reused across images). A ``layout`` given with a file that names its own layout
    (JSON) only has to agree with it: its joints must all be in the file's layout.

    Raises:
        ConfigError: ``layout`` contradicts the file's layout.
        NoUsableKeypointsError: the file lists people for the image, none with a usable keypoint.
    """
    from smplify.detectors.base import counting_unusable

    det = reader if reader is not None else keypoint_reader(path, layout)
    with counting_unusable() as dropped:
        people = list(det.detect(None, image_path=image_path))
    if not people and dropped[0]:
        for_image = f" for {image_path!r}" if image_path else ""
        raise NoUsableKeypointsError(
            f"keypoint file {str(path)!r} lists {dropped[0]} {'person' if dropped[0] == 1 else 'people'}{for_image} "
            "but none has a usable keypoint (every coordinate NaN/inf or every confidence 0); check the file's "
            "values and confidences (or --layout)")
    if layout is not None:
        want = get_layout(layout)
        for k in people:
            have = get_layout(k.layout)
            if have.name != want.name and not set(want.joints) <= set(have.joints):
                raise ConfigError(f"--layout {want.name} contradicts {str(path)!r}, which holds {have.name} "
                                  "keypoints; drop --layout (the file names its layout) or give the right one")
    return people


def people_source(*, keypoints=None, layout: str | None = None, detector: str = "blazepose",
                  detector_options: dict | None = None, mask: str | None = None,
                  points3d=None) -> Callable[[], Callable]:
    """A factory of ``source(image_bgr, image_path) -> people`` for :func:`smplify.photos.batch.fit_photos`.

    ``keypoints``: a keypoint file / folder (read, no detector), a list of :class:`Keypoints2D`
    (the same people for every image), or ``None`` (the ``detector`` spec with its options runs).
    ``mask``: the people's masks, a PNG file or folder (see ``smplify.detectors.user_masks``), or
    ``"auto"`` (the bundled BlazePose's own). ``points3d``: the people's own 3D keypoints (see
    :func:`fit_image`), replacing the detector's. The file's reader is built, and so checked, here;
    the detector is built when the factory is called (in the reading thread).
    """
    if points3d is not None:
        inner = people_source(keypoints=keypoints, layout=layout, detector=detector,
                              detector_options=detector_options, mask=mask)
        return lambda: _with_points3d(inner(), points3d)
    if keypoints is None:
        def make_detector():
            from smplify.photos.detect import detector_beside_fitting

            det = detector_beside_fitting(detector, detector_options)
            if mask == "auto":
                det.enable_masks("roi+selfie")
            return _with_masks(lambda image, path: det.detect(image, image_path=path), mask)

        return make_detector
    if isinstance(keypoints, (str, os.PathLike)):
        reader = keypoint_reader(keypoints, layout)
        read = lambda image, path: load_keypoints_file(keypoints, layout, path, reader=reader)  # noqa: E731
        return lambda: _with_masks(read, mask)
    given = list(keypoints)
    return lambda: _with_masks(lambda image, path: given, mask)


def _with_masks(source: Callable, mask: str | None) -> Callable:
    """``source`` whose people carry the masks of the ``mask`` file or folder (in the source's order)."""
    if not mask or mask == "auto":
        return source

    def masked(image, path):
        people = list(source(image, path))
        if image is None:
            return people
        import sys

        from smplify.detectors.user_masks import attach_user_masks

        people, note = attach_user_masks(people, mask, path, image.shape[:2])
        if note:
            print(f"smplify: note: {note}", file=sys.stderr)
        return people

    return masked


def _with_points3d(source: Callable, points3d) -> Callable:
    """``source`` whose people carry the 3D points ``points3d`` (a file path or a read file) holds
    for each image (people without an entry keep theirs)."""
    from smplify.detectors.keypoints3d_file import Keypoints3DFile, read_keypoints3d

    read: dict = {}  # a path is read once per 2D layout (an NPY file takes the people's)

    def with_3d(image, path):
        people = list(source(image, path))
        if not people:
            return people
        f = points3d
        if not isinstance(points3d, Keypoints3DFile):
            layout = people[0].layout
            if layout not in read:
                read[layout] = read_keypoints3d(points3d, layout=layout, frame="camera_axes")
            f = read[layout]
        return _attach_points3d(people, f, path)

    return with_3d


def _attach_points3d(people: list[Keypoints2D], source, image_path: str | None) -> list[Keypoints2D]:
    """``people`` carrying the 3D points that ``source`` (a file path or a read file) holds for
    ``image_path`` (all of them untouched when it holds none)."""
    from smplify.detectors.keypoints3d_file import Keypoints3DFile, attach_points3d, read_keypoints3d

    f = source if isinstance(source, Keypoints3DFile) else read_keypoints3d(
        source, layout=people[0].layout, frame="camera_axes")
    # an NPY file of one image has no names: its first entry is this image's
    entries = f.for_image(image_path, index=0 if image_path is None or f.path.suffix.lower() == ".npy" else None)
    return attach_points3d(list(people), entries) if entries else list(people)


def detector_options_for(model, detector: str, options: dict | None, *, hands: bool = True,
                         face: bool = True) -> dict:
    """``options`` of the ``detector`` for fitting ``model``: BlazePose also finds the hands and
    the face mesh (``hands=True, face=True``) for a model with fingers and a face
    (``"anny-hands-face"``), unless ``options`` say otherwise or the fit ignores them
    (``hands`` / ``face`` False: ``FitConfig.hands`` / ``face``)."""
    from smplify.body.registry import base_spec

    out = dict(options or {})
    spec = model if isinstance(model, str) else getattr(model, "name", "")
    if detector.strip().lower() != "blazepose" or base_spec(spec) == spec:
        return out
    out.setdefault("hands", bool(hands))
    out.setdefault("face", bool(face))
    return out


def fit_images(images, *, keypoints=None, layout: str | None = None, detector: str = "blazepose",
               detector_options: dict | None = None, source=None, model="anny", camera: Camera | None = None,
               focal: float | None = None, fov: float | None = None, intrinsics: str | None = None,
               config: FitConfig | None = None, ranking: RankingConfig | None = None, batch_people: int = 32,
               batch_images: int = 16, heights: Sequence[float | None] | None = None, points3d=None,
               mask: str | None = None, silhouette: bool = False, clothing: bool = False):
    """Fit bodies to the people of many photos, several images per batch; yields
    :class:`~smplify.photos.batch.ImageFit` per image, in order (a bad image carries its ``error``).

    Reading and detection run ahead in a thread; the people of several images are fitted as one
    tensor problem, each equal to its image's own fit to rounding. The arguments are those of
    :func:`fit_image`; ``ranking`` (default :class:`~smplify.keypoints.ranking.RankingConfig`)
    orders and filters detected people (given keypoints keep their order unless ``ranking`` is
    given), ``source`` is a :func:`people_source` built before (it replaces ``keypoints``,
    ``layout``, ``detector``, its options, ``points3d`` and ``mask``); ``heights`` go to every image's
    first people (after the ranking); a batch is fitted once it holds ``batch_people``
    people or ``batch_images`` images (1: image by image).
    """
    from smplify.photos.batch import fit_photos

    given = keypoints is not None or source is not None
    if silhouette:
        from smplify.fitting.config import FitConfig
        from smplify.fitting.silhouette_rows import with_silhouette

        config = with_silhouette(config if config is not None else FitConfig())
        mask = mask or ("auto" if keypoints is None else None)
    if clothing:
        mask = mask or ("auto" if keypoints is None else None)
        own = not isinstance(keypoints, (str, os.PathLike)) and any(getattr(k, "mask", None) is not None
                                                                    for k in keypoints or ())
        if mask is None and source is None and not own:
            raise ConfigError("clothing=True fits a layer to the people's masks; give mask='auto' (the detector's) "
                              "or mask=FILE_OR_DIR with the keypoints")
    if source is None:
        source = people_source(keypoints=keypoints, layout=layout, detector=detector, points3d=points3d, mask=mask,
                               detector_options=detector_options_for(
                                   model, detector, detector_options, hands=config is None or config.hands,
                                   face=config is None or config.face is not False))
    rank = ranking if ranking is not None or given else RankingConfig()
    cam_kw = {"camera": camera, "focal": focal, "fov": fov, "intrinsics": intrinsics}
    fits = fit_photos(images, source, model=model, config=config, camera_kw=cam_kw, ranking=rank,
                      batch_people=batch_people, batch_images=batch_images, heights=heights)
    yield from (_clothed(fits, model) if clothing else fits)


def _clothed(fits, model):
    """``fits`` with each result's people carrying their clothing layers (``PersonFit.clothing``)."""
    from smplify.fitting.clothing import with_clothing

    body = None
    for fit in fits:
        if fit.result is not None:
            body = body or _body(model)[0]
            if getattr(body, "name", None) != fit.result.body_model:
                from smplify.body.registry import hands_face_spec, load_body_model

                if hands_face_spec(body.name) == fit.result.body_model:  # SMPLify-X mode fitted the hands-face body
                    body = load_body_model(fit.result.body_model)
            fit.result = with_clothing(body, fit.result)
        yield fit


def fit_image(image_or_path, *, keypoints=None, layout: str | None = None, detector: str = "blazepose",
              model="anny", camera: Camera | None = None, focal: float | None = None,
              fov: float | None = None, intrinsics: str | None = None,
              config: FitConfig | None = None, ranking: RankingConfig | None = None,
              heights: Sequence[float | None] | None = None, points3d=None, mask: str | None = None,
              silhouette: bool = False, clothing: bool = False) -> FitResult:
    """Fit bodies to the people in a photo.

    Args:
        image_or_path: a path or an ``(H, W, 3)`` uint8 BGR array.
        keypoints: people given instead of detecting them: a list of :class:`Keypoints2D`, or the
            path of a keypoint file (OpenPose / COCO JSON, CSV, NPY; see ``layout``).
        layout: the layout of a CSV/NPY keypoint file (``coco17``, ``body25``, ``blazepose33``,
            ``wholebody133``, ``h36m17``, ...); with a JSON file it must agree with the file's.
        detector: detector spec when ``keypoints`` is ``None`` (see ``smplify detectors``).
        model: body spec or model.
        camera, focal, fov, intrinsics: intrinsics, in order of trust user > EXIF > default FOV
            (see :func:`smplify.camera.resolve_camera`); at most one of them.
        config: fitter settings.
        ranking: order and filtering of detected people (:mod:`smplify.keypoints.ranking`):
            ``people[0]`` is the photo's subject; duplicates and people mostly outside the image
            are left out.
        heights: the people's standing heights in metres, in the people's order (the ranked
            order for a detector: the subject first; ``None`` where unknown); the first
            ``len(heights)`` people get them. See :func:`fit_keypoints`.
        points3d: the people's own 3D keypoints, a cue for their limbs' depth (the
            ``bone_directions`` term): the path of a 3D keypoint file (a lifter's output, see
            :mod:`smplify.detectors.keypoints3d_file`; NPY files are read as ``camera_axes`` metres
            in the 2D people's layout) or a read :class:`~smplify.detectors.keypoints3d_file.Keypoints3DFile`.
            Its entries for this image replace the detector's own 3D points.
        mask: the people's masks: ``"auto"`` (the detector's), or a PNG file or folder (see
            :func:`people_source`).
        silhouette: also fit each person's mask (the silhouette stage,
            :func:`smplify.fitting.silhouette_rows.with_silhouette`, added to ``config``); without
            ``mask``, a detector's own masks (``"auto"``). Off by default (docs/tuning.md, "Silhouette").
        clothing: also fit each masked person's clothing layer, the body held (the body result is
            the same as without): ``person.clothing`` is a :class:`~smplify.fitting.clothing.ClothingLayer`
            (``vertices (V, 3)`` camera frame and ``offsets (V, 3)`` rest pose, metres), ``None`` for
            a person without a usable mask. Without ``mask``, a detector's own masks (``"auto"``);
            given ``keypoints`` need ``mask`` or masks of their own (``Keypoints2D.with_mask``),
            else ``ConfigError``.
    Returns:
        :class:`FitResult` (``timings`` includes ``"detect"``).
    Raises:
        SmplifyError: the image cannot be read, or the settings are wrong.
    """
    if not isinstance(image_or_path, (str, os.PathLike, np.ndarray)):
        raise ConfigError(f"fit_image needs a path or an (H, W, 3) array, got {type(image_or_path).__name__}")
    (fit,) = fit_images([image_or_path], keypoints=keypoints, layout=layout, detector=detector, model=model,
                        camera=camera, focal=focal, fov=fov, intrinsics=intrinsics, config=config, ranking=ranking,
                        heights=heights, points3d=points3d, mask=mask, silhouette=silhouette, clothing=clothing)
    if fit.error is not None:
        raise fit.error
    return fit.result
