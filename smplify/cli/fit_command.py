"""``smplify IMAGE... [--keypoints FILE --layout NAME] [--focal PX | --fov DEG | --intrinsics fx,fy,cx,cy]
[--model anny | smpl:PATH | smplx:PATH] [--out DIR] [--detector SPEC]``: fit bodies to photos.

Photos go through :func:`smplify.api.fit_images`: reading and detection run ahead in a thread,
the people of several images are fitted as one batch. For every image it writes
``DIR/<image stem>/result.json`` (schema: ``smplify/io/result.schema.json``) atomically, then the
meshes and pictures of :mod:`smplify.io`, and prints one line per image (with a progress bar for
several). With ``--keypoints`` no detector runs. Videos, globs, ``.txt`` lists and ``--sequence``
folders go to :mod:`smplify.cli.video_args`. The fitting flags are :mod:`smplify.cli.fit_flags`.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from smplify.errors import ConfigError, NoUsableKeypointsError, OutputError, SmplifyError

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help="image files, folders of images, videos, quoted globs or .txt lists of frames "
                             "(a folder is a video's frames with --sequence)")
    parser.add_argument("--out", default="smplify_out", metavar="DIR",
                        help="output folder; each image gets DIR/<stem>/ (default: ./smplify_out)")
    parser.add_argument("--keypoints", metavar="FILE", default=None,
                        help="use these 2D keypoints instead of a detector: OpenPose/COCO JSON, "
                             "or CSV/NPY rows x,y,conf (then give --layout)")
    parser.add_argument("--layout", metavar="NAME", default=None,
                        help="layout of --keypoints: coco17, body25, blazepose33, wholebody133, h36m17, ... "
                             "(needed for CSV/NPY; with JSON it must agree with the file)")
    parser.add_argument("--mask", metavar="FILE_OR_DIR", default=None,
                        help="person masks, written as DIR/<stem>/mask.png: a binary or label PNG, or a folder "
                             "of <image stem>.png / <stem>_<person>.png; 'auto': the bundled detector's")
    cam = parser.add_argument_group("camera (default: EXIF focal length, else a 55 degree field of view)")
    ex = cam.add_mutually_exclusive_group()
    ex.add_argument("--focal", type=float, metavar="PX", help="focal length in pixels")
    ex.add_argument("--fov", type=float, metavar="DEG", help="field of view across the longer image side")
    ex.add_argument("--intrinsics", metavar="FX,FY,CX,CY", help="full pinhole intrinsics in pixels")
    parser.add_argument("--model", default="anny", metavar="SPEC",
                        help="body model: anny (default), smpl:PATH, smplh:PATH, smplx:PATH")
    parser.add_argument("--batch", type=int, default=16, metavar="N",
                        help="photos fitted together as one batch, at most (default 16; 1 = one by one; "
                             "batched fits reach the same quality, not the same bits)")
    parser.add_argument("--timings", action="store_true",
                        help="print where the run's time went (start-up, detect, fit, write, render) on stderr")
    from smplify.cli.detect_command import add_detector_arguments
    from smplify.cli.fit_flags import add_fit_arguments
    from smplify.cli.video_args import add_video_arguments
    from smplify.io.options import add_output_arguments

    add_fit_arguments(parser)
    add_detector_arguments(parser)
    add_output_arguments(parser)
    add_video_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from smplify.cli.video_args import run_video_inputs, wants_video
    from smplify.util.out_lock import out_lock

    video = wants_video(args)  # video files, quoted globs, .txt frame lists, folders with --sequence
    for flag in ("clothing", "silhouette"):  # before the --mask advice, which a video could not follow
        if video and getattr(args, flag, False):
            raise ConfigError(f"--{flag} works on images only for now (video frames keep no masks); "
                              f"fit the frames as images (a folder without --sequence), or drop --{flag}")
    if getattr(args, "silhouette", False) and not getattr(args, "mask", None):
        raise ConfigError("--silhouette fits people to their masks; give --mask auto or --mask FILE_OR_DIR too")
    if getattr(args, "clothing", False) and not getattr(args, "mask", None):
        raise ConfigError("--clothing fits a layer to the people's masks; give --mask auto or --mask FILE_OR_DIR too")
    if video and getattr(args, "mask", None):
        raise ConfigError("--mask works on images only for now (video frames keep no masks); "
                          "fit the frames as images, or drop --mask")
    with out_lock(args.out):  # a second run on this --out stops here (see smplify/util/out_lock.py)
        return run_video_inputs(args) if video else run_photos(args)


def run_photos(args: argparse.Namespace) -> int:
    """Fit every photo of ``args.inputs``; returns the exit code (1 when an image failed)."""
    from smplify import api
    from smplify.cli.detect_command import collect_images, detector_options, output_stems
    from smplify.cli.fit_flags import config_from_args, ranking_from_args
    from smplify.io.options import OutputOptions
    from smplify.util.out_paths import inside

    if args.layout and not args.keypoints:
        raise ConfigError("--layout describes a --keypoints file; give --keypoints FILE too")
    t_main = getattr(args, "started", None) or time.perf_counter()
    opts = OutputOptions.from_args(args)  # a bad output flag fails before any fitting
    ranking = ranking_from_args(args) if not args.keypoints or args.max_people else None
    if args.batch < 1:
        raise ConfigError(f"--batch {args.batch} must be >= 1 (photos fitted together)")
    images = collect_images(args.inputs)
    source = _check_keypoint_settings(args, images)
    if source is None:  # the detector's set-up runs while this thread imports torch below
        det = args.detector or "blazepose"
        det_opts = api.detector_options_for(args.model, det, detector_options(args),
                                            hands=not getattr(args, "no_hands", False),
                                            face=not getattr(args, "no_face", False))
        source = _built_ahead(api.people_source(detector=det, detector_options=det_opts, mask=args.mask))
    _check_run_settings(args)
    cfg = config_from_args(args)
    fits = api.fit_images(images, source=source, model=args.model, focal=args.focal, fov=args.fov,
                          intrinsics=args.intrinsics, config=cfg, ranking=ranking,
                          batch_images=args.batch, batch_people=2 * args.batch,
                          heights=getattr(args, "height", None))
    report = _Report(args, len(images), t_main)
    # One writer thread: a batch's files are written while the next batch fits (zlib, PNG and the
    # software renderer release the GIL). Lines and errors come out in input order.
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="smplify-write") as pool:
        pending: deque = deque()
        for fit, stem in zip(fits, output_stems(images)):
            report.arrived()
            if fit.error is not None and (isinstance(fit.error, OutputError) or len(images) == 1):
                raise fit.error
            job = None if fit.error is not None else pool.submit(_write, fit, inside(args.out, Path(args.out) / stem),
                                                                 args, opts, report)
            pending.append((fit, job))
            while pending and (pending[0][1] is None or pending[0][1].done()):
                report.done(*pending.popleft())
        while pending:
            report.done(*pending.popleft())
    return report.close()


def _write(fit, out_dir: Path, args: argparse.Namespace, opts, report) -> dict:
    from smplify.body.registry import load_body_model
    from smplify.io.outputs import write_fit_outputs

    result = dataclasses.replace(fit.result, body_model=args.model)
    paths = dict(write_fit_outputs(result, fit.image, out_dir, body=load_body_model(args.model), options=opts,
                                   timings=report.io))
    if args.mask and any(p.keypoints2d.mask is not None for p in result.people):
        from smplify.io.mask_png import write_mask_png

        paths["mask.png"] = write_mask_png(out_dir / "mask.png", [p.keypoints2d for p in result.people],
                                           fit.image.shape[:2])
    if getattr(args, "clothing", False):
        from smplify.io.clothing_outputs import write_clothing_outputs

        t0 = time.perf_counter()
        paths.update(write_clothing_outputs(result, fit.image, out_dir, load_body_model(args.model), opts))
        report.io["clothing"] = report.io.get("clothing", 0.0) + time.perf_counter() - t0
    return paths


class _Report:
    """The per-image lines, the progress bar of a batch, the failures and ``--timings``."""

    def __init__(self, args: argparse.Namespace, n: int, t_main: float) -> None:
        self.args, self.n, self.t_main, self.fails = args, n, t_main, 0
        self.fail_codes: set[int] = set()
        self.io: dict[str, float] = {}
        self.fit = self.detect = 0.0
        self.t_first_fit: float | None = None
        self.t_results: float | None = None
        self.bar = None
        if n > 1:
            from tqdm import tqdm

            # images/s and the time left; off when stderr is not a terminal (logs, pipes)
            self.bar = tqdm(total=n, unit="image", desc="fit", dynamic_ncols=True, file=sys.stderr, disable=None)

    def _print(self, line: str, err: bool = False) -> None:
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr if err else sys.stdout)
        else:
            print(line, file=sys.stderr if err else sys.stdout)

    def arrived(self) -> None:
        if self.t_results is None:
            self.t_results = time.perf_counter()

    def done(self, fit, job) -> None:
        """Report one image: its error, or its files once ``job`` (the write) has finished."""
        if job is None:
            self.failed(fit)
        else:
            self.written(fit, job.result())  # an OutputError of the write is raised here

    def failed(self, fit) -> None:
        msg = str(fit.error)
        self._print(f"smplify: error: {msg if str(fit.path) in msg else f'{fit.path}: {msg}'}", err=True)
        self.fails += 1
        self.fail_codes.add(int(getattr(fit.error, "exit_code", 1)))
        if self.bar is not None:
            self.bar.update(1)

    def written(self, fit, paths: dict) -> None:
        res, t = fit.result, fit.result.timings
        if self.t_first_fit is None:  # the first batch's fit began this long before its results came
            self.t_first_fit = self.t_results - self.t_main - t.get("total", 0.0)
        self.fit += t.get("total", 0.0) / max(t.get("images_in_batch", 1.0), 1.0)
        self.detect += t.get("detect", 0.0)
        n, n_ok = len(res.people), sum(p.ok for p in res.people)
        left = f"; left out {len(fit.dropped)} detection(s): {fit.dropped[0][1]}" if fit.dropped else ""
        if n == 0 and self.args.keypoints:
            line = (f"no person in {self.args.keypoints} for {fit.path} (no keypoint with confidence > 0) "
                    f"-> {paths.get('result.json')} (empty)")
        elif n == 0:
            line = f"no person found in {fit.path} -> {paths.get('result.json')} (empty){left}"
        else:
            notes = sorted({w for p in res.people for w in p.quality.warnings})
            line = (f"{fit.path}: {n_ok}/{n} people fitted in {fit.seconds:.2f} s (camera: {res.camera_source}, "
                    f"f={res.camera.fx:.0f} px) -> {Path(paths['result.json']).parent}"
                    f"{'; warnings: ' + '; '.join(notes) if notes else ''}{left}")
        self._print(line)
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> int:
        if self.bar is not None:
            self.bar.close()
        if self.args.timings:
            total = time.perf_counter() - self.t_main
            print(f"smplify: timings: start-up {self.t_first_fit or 0.0:.3f} s (main() to the first fit), "
                  f"detect {self.detect:.3f} s, fit {self.fit:.3f} s, write {self.io.get('write', 0.0):.3f} s, "
                  f"render {self.io.get('render', 0.0):.3f} s, "
                  + (f"clothing {self.io['clothing']:.3f} s, " if "clothing" in self.io else "")
                  + f"total {total:.3f} s (from main() at "
                  f"{self.t_main:.3f} s of time.perf_counter)", file=sys.stderr)
        if self.fails:
            print(f"smplify: {self.fails} of {self.n} images failed; the others were written to {self.args.out}",
                  file=sys.stderr)
        if not self.fails:
            return 0
        # Every failure of one kind with its own status (all images' keypoints unusable: 3) keeps it.
        return self.fail_codes.pop() if len(self.fail_codes) == 1 else 1


def _built_ahead(factory):
    """Run ``factory()`` (a detector's set-up: imports, onnxruntime sessions) in a thread from now
    on; returns a factory that hands its result over (or raises its error)."""
    box: dict = {}

    def build():
        try:
            box["source"] = factory()
        except BaseException as e:  # noqa: BLE001 - raised where the source is asked for
            box["error"] = e

    t = threading.Thread(target=build, name="smplify-detector-setup", daemon=True)
    t.start()

    def get():
        t.join()
        if "error" in box:
            raise box["error"]
        return box["source"]

    return get


def _check_run_settings(args: argparse.Namespace) -> None:
    """Fail before the first image on camera flags and an output folder that would fail every
    image the same way."""
    from smplify.camera import resolve_camera
    from smplify.util.atomic import ensure_output_dir

    if args.focal is not None or args.fov is not None or args.intrinsics is not None:
        # Validates the values; the image size only matters to where the principal point may lie.
        resolve_camera(4096, 4096, focal=args.focal, fov=args.fov, intrinsics=args.intrinsics)
    ensure_output_dir(args.out)


def _check_keypoint_settings(args: argparse.Namespace, images: list[Path]):
    """Fail before the first image on ``--layout``, ``--mask`` and ``--keypoints`` settings that
    would fail every image the same way; returns the people source of
    :func:`smplify.api.people_source` for ``--keypoints`` (its file read once for all images),
    else ``None`` (the detector runs)."""
    if args.layout:
        from smplify.keypoints import get_layout

        get_layout(args.layout)  # LayoutError naming the known layouts
    source = None
    if args.mask == "auto" and (args.keypoints or (args.detector or "blazepose").lower() != "blazepose"):
        raise ConfigError("--mask auto takes the masks of the bundled blazepose detector; with --keypoints "
                          "or another detector give mask files: --mask FILE_OR_DIR")
    if args.mask and args.mask != "auto" and not Path(args.mask).exists():
        raise ConfigError(f"--mask {args.mask!r} does not exist; give a mask PNG, a folder of them, or 'auto'")
    if args.keypoints:
        from smplify import api

        source = api.people_source(keypoints=args.keypoints, layout=args.layout, mask=args.mask)
        if images and Path(args.keypoints).is_file():  # one file for all images: a malformed file fails once
            try:
                source()(None, str(images[0]))
            except NoUsableKeypointsError:
                if len(images) == 1:
                    raise  # else the other images may have usable entries: each image reports its own
        if len(images) > 1 and not Path(args.keypoints).is_dir():
            print("smplify: note: one --keypoints file for several images: each image takes its own "
                  "entries from it", file=sys.stderr)
    return source
