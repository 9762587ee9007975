"""`fit_photos`: photos fitted in batches, their reading and detection running ahead in a thread.

Pipeline: an :class:`~smplify.util.ahead.Ahead` thread builds the people source (the detector's
sessions load there), then reads each image, resolves its camera, finds and ranks its people
(:func:`smplify.keypoints.ranking.rank_people`), two images at a time. Meanwhile the consumer's
thread loads the body model; then the people of several images are fitted as one tensor problem
(:func:`smplify.fitting.fitter.fit_images`: each problem has its own line search and stopping
test, so every result equals the image's own fit to rounding), two batches at once where
:func:`fit_workers` allows. Results come out in input order;
an image that cannot be read or fitted comes out with its ``error`` and the others go on.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from smplify.errors import SmplifyError
from smplify.keypoints import Keypoints2D
from smplify.keypoints.ranking import RankingConfig, rank_people
from smplify.util.ahead import Ahead
from smplify.util.threads import torch_threads

__all__ = ["ImageFit", "PeopleSource", "fit_photos"]

#: ``source(image_bgr, image_path) -> people``; built by a factory inside the reading thread.
PeopleSource = Callable[[np.ndarray, "str | None"], Sequence[Keypoints2D]]


@dataclasses.dataclass
class ImageFit:
    """One photo's outcome.

    Attributes:
        path: the image's path (``None`` for an array).
        image: ``(H, W, 3)`` uint8 BGR, or ``None`` when it could not be read.
        result: the :class:`~smplify.fitting.result.FitResult`, or ``None`` on error.
        error: the :class:`~smplify.errors.SmplifyError` that stopped this image, or ``None``.
        dropped: ``(person, reason)`` of the detections the ranking left out.
        seconds: this image's share of the wall time (its reading and detection, plus the
            batch's fit divided among its images).
    """

    path: str | None
    image: np.ndarray | None = None
    result: object | None = None
    error: SmplifyError | None = None
    dropped: list = dataclasses.field(default_factory=list)
    seconds: float = 0.0


@dataclasses.dataclass
class _Ready:
    fit: ImageFit
    camera: object | None = None
    camera_source: str | None = None
    people: list = dataclasses.field(default_factory=list)
    detect_s: float = 0.0


def _read(item) -> tuple[str | None, np.ndarray]:
    if isinstance(item, np.ndarray):
        from smplify.errors import InputFileError

        if item.ndim != 3 or item.shape[2] != 3:
            raise InputFileError(f"image array has shape {item.shape}, expected (H, W, 3) uint8 BGR")
        return None, item
    from smplify.util.images import read_image

    return str(item), read_image(item)


def _with_heights(people: list, heights) -> list:
    """The first ``len(heights)`` of ``people`` with those standing heights (metres; ``None``: unknown)."""
    if not heights:
        return people
    return [kp if i >= len(heights) or heights[i] is None else kp.with_height(heights[i])
            for i, kp in enumerate(people)]


def _prepare(item, source: PeopleSource, camera_kw: dict, ranking: RankingConfig | None, heights=None) -> _Ready:
    t0 = time.perf_counter()
    path = None if isinstance(item, np.ndarray) else str(item)
    try:
        path, image = _read(item)
        H, W = image.shape[:2]
        people = list(source(image, path))
        dropped = []
        if ranking is not None:
            ranked = rank_people(people, W, H, ranking)
            people, dropped = ranked.people, ranked.dropped
        people = _with_heights(people, heights)
        from smplify.camera import resolve_camera  # torch: by now imported by the fitting side

        cam, cam_source = resolve_camera(W, H, image=path, **camera_kw)
    except SmplifyError as e:
        return _Ready(ImageFit(path, error=e, seconds=time.perf_counter() - t0))
    dt = time.perf_counter() - t0
    return _Ready(ImageFit(path, image, dropped=dropped, seconds=dt), cam, cam_source, people, dt)


def _prepared(items: Sequence, make_source: Callable[[], PeopleSource], camera_kw: dict,
              ranking: RankingConfig | None, heights=None, workers: int = 2) -> Iterator[_Ready]:
    """The images prepared ``workers`` at a time, in input order.

    Two at once so that the first batches fill twice as fast while the second core has no fit
    yet (onnxruntime's sessions release the GIL and may run concurrently; each image's people
    depend on that image alone, so the order of the work changes nothing).
    """
    source = make_source()
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="smplify-detect") as pool:
        window: deque = deque()
        for item in items:
            window.append(pool.submit(_prepare, item, source, camera_kw, ranking, heights))
            if len(window) > workers:
                yield window.popleft().result()
        while window:
            yield window.popleft().result()


def _fit_group(body, group: list[_Ready], cfg, model_spec: str) -> None:
    """Fit the readable images of ``group`` as one batch (one by one if the batch fails)."""
    from smplify.fitting.fitter import fit_images

    todo = [r for r in group if r.fit.error is None]
    if not todo:
        return
    t0 = time.perf_counter()
    try:
        results = fit_images(body, [(r.people, r.camera, r.fit.path) for r in todo], cfg, model_spec=model_spec)
    except SmplifyError:
        if len(todo) == 1:
            raise
        for r in todo:  # find the image that fails; the others keep their fits
            try:
                _fit_group(body, [r], cfg, model_spec)
            except SmplifyError as e:
                r.fit.error = e
        return
    share = (time.perf_counter() - t0) / len(todo)
    for r, res in zip(todo, results):
        timings = dict(res.timings) | {"detect": r.detect_s, "images_in_batch": float(len(todo))}
        r.fit.result = dataclasses.replace(res, camera_source=r.camera_source, timings=timings)
        r.fit.seconds += share


def fit_photos(items: Iterable, make_source: Callable[[], PeopleSource], *, model="anny", config=None,
               camera_kw: dict | None = None, ranking: RankingConfig | None = RankingConfig(),
               batch_people: int = 32, batch_images: int = 16, depth: int = 32,
               heights=None) -> Iterator[ImageFit]:
    """Fit every photo of ``items``; yields one :class:`ImageFit` per item, in order.

    Args:
        items: image paths or ``(H, W, 3)`` uint8 BGR arrays.
        make_source: returns the people source (e.g. a detector's ``detect``); called once, in
            the reading thread, so a detector's set-up runs beside the body model's loading.
        model: a body spec (``"anny"``, ``"smpl:PATH"``) or a built body model.
        config: :class:`~smplify.fitting.config.FitConfig` (its ``threads`` apply to the fit).
        camera_kw: ``camera`` / ``focal`` / ``fov`` / ``intrinsics`` for
            :func:`~smplify.camera.resolve_camera` (at most one), shared by every image.
        ranking: how people are ordered and filtered; ``None`` keeps the source's people as given.
        batch_people, batch_images: a batch is fitted once it holds this many people or images
            (in input order, so that the same inputs give the same batches).
        depth: images read and detected ahead of the fitting at most.
        heights: standing heights in metres (``None``: unknown) for each image's first people,
            in order (after the ranking).
    """
    from smplify.body.registry import load_body_model
    from smplify.fitting.config import FitConfig

    items = list(items)
    cfg = config or FitConfig()
    workers = fit_workers(cfg, batch_images)
    # torch's threads set once for every worker: each fit's own set-and-restore is then a no-op,
    # so two workers cannot restore each other's setting mid-fit
    with Ahead(lambda: _prepared(items, make_source, dict(camera_kw or {}), ranking, heights), depth=depth,
               name="smplify-photos") as ahead, torch_threads(cfg.threads), \
            ThreadPoolExecutor(max_workers=workers, thread_name_prefix="smplify-fit") as pool:
        body = load_body_model(model) if isinstance(model, str) else model  # while the thread detects
        spec = model if isinstance(model, str) else getattr(model, "name", "custom")
        pending: deque = deque()
        while True:  # batches by count, not by timing: the same inputs give the same batches and fits
            group = ahead.take(batch_images, fits=lambda g: sum(len(r.people) for r in g) < batch_people)
            if group:
                pending.append((group, pool.submit(_fit_group, body, group, cfg, spec)))
            while pending and (not group or len(pending) >= workers or pending[0][1].done()):
                done, job = pending.popleft()
                job.result()
                yield from (r.fit for r in done)
            if not group:
                return


def fit_workers(cfg, batch_images: int) -> int:
    """Batches fitted at once: two on a multi-core machine when each fit runs on one torch thread.

    A batched fit on one thread leaves the second core to the detection and the writing, which
    need about half of what the fits do; a second batch fitted beside the first uses the rest
    (torch releases the GIL in its kernels; every batch is still its own tensor problem, so the
    fits are bit for bit those of one worker). ``batch_images`` 1 stays one image after another.
    """
    return 2 if batch_images > 1 and cfg.threads == 1 and (os.cpu_count() or 1) >= 2 else 1
