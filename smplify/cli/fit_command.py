"""``smplify IMAGE... [--keypoints FILE --layout NAME] [--focal PX | --fov DEG | --intrinsics fx,fy,cx,cy]
[--model anny | smpl:PATH | smplx:PATH] [--out DIR] [--detector SPEC]``: fit bodies to photos.

For every image it writes ``DIR/<image stem>/result.json`` (schema: :mod:`smplify.fitting.result`),
atomically, plus the meshes and pictures of :mod:`smplify.io` when that part is installed, and
prints one line per image. With ``--keypoints`` no detector runs. The config flags map onto
:class:`smplify.fitting.config.FitConfig`.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

from smplify.errors import ConfigError, OutputError, SmplifyError

__all__ = ["add_arguments", "run", "config_from_args"]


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
                        help="layout of --keypoints: coco17, body25, blazepose33, wholebody133, h36m17, ...")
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
    g = parser.add_argument_group("fitting")
    g.add_argument("--pose-prior", choices=("gmm", "vae", "l2", "none"), default=None,
                   help="pose prior (default: gmm for anny; l2 for SMPL-family models)")
    g.add_argument("--pose-space", choices=("axis_angle", "vae_latent"), default=None,
                   help="optimise joint rotations (default) or the VAE latent code (needs --pose-prior vae)")
    g.add_argument("--no-capsules", action="store_true", help="switch off the interpenetration penalty")
    g.add_argument("--no-bending", action="store_true", help="switch off the elbow/knee bending prior")
    g.add_argument("--no-gravity", action="store_true",
                   help="switch off the gravity prior (upright torso and legs, camera roughly level); "
                        "for people upside down or lying, or a camera looking straight down")
    g.add_argument("--no-hands", action="store_true", help="ignore hand keypoints (no SMPLify-X hand fitting)")
    g.add_argument("--face", action="store_true", help="also fit face keypoints (when the body has them)")
    g.add_argument("--hypotheses", type=int, default=None, metavar="N",
                   help="orientation hypotheses: N yaws evenly spaced (default 4; 1 = facing the camera only)")
    g.add_argument("--retrieved", type=int, default=None, metavar="N",
                   help="also start from the N corpus poses whose projection matches the keypoints best "
                        "(default 4; 0 = off)")
    g.add_argument("--sigma", type=float, default=None, metavar="PCT",
                   help="robust reprojection scale, percent of the person's height (default 15)")
    g.add_argument("--max-iters", type=int, default=None, metavar="N",
                   help="iterations per annealing stage at most (default per stage: 30-40)")
    g.add_argument("--converge", action="store_true",
                   help="run each person's winning fit on until it converges (up to 100 more iterations of the "
                        "last stage) instead of stopping at the stage's cap: a lower 2D error, 1.0-1.1x the time")
    lc = g.add_mutually_exclusive_group()
    lc.add_argument("--fit-local-changes", action="store_true",
                    help="anny: fit the 9 skeleton lengths and widths (torso_length ... neck_length) in videos "
                         "too (images fit them by default; video windows hold them at 0)")
    lc.add_argument("--hold-local-changes", action="store_true",
                    help="anny: hold the 9 skeleton lengths and widths at 0 in images too")
    g.add_argument("--fix-shape", default=None, metavar="NAMES",
                   help="comma-separated shape parameters held at the model's default instead of fitted "
                        "(replaces the model's default list), "
                        "e.g. torso_length,thigh_length (result.json lists a model's names as shape_names; "
                        "anny: gender, age, muscle, weight, height, proportions, torso_length, waist_to_hip, "
                        "thigh_length, shin_length, upper_arm_length, forearm_length, shoulder_width, "
                        "hip_width, neck_length)")
    g.add_argument("--threads", type=int, default=0, metavar="N", help="torch CPU threads (default: torch's)")
    g.add_argument("--height", type=_heights_arg, default=None, metavar="M[,M...]",
                   help="the people's standing heights in metres, largest person first (the body is sized "
                        "to it, which fixes its depth)")
    g.add_argument("--floor", action="store_true",
                   help="refit everyone with their lowest points on one floor per image (people on one floor)")
    from smplify.cli.detect_command import add_detector_arguments

    add_detector_arguments(parser)
    from smplify.io.options import add_output_arguments

    add_output_arguments(parser)
    from smplify.cli.video_args import add_video_arguments

    add_video_arguments(parser)


def config_from_args(args: argparse.Namespace):
    """The :class:`FitConfig` the fitting flags describe (unset flags keep the defaults)."""
    from smplify.fitting.config import FitConfig

    cfg = FitConfig()
    pri = cfg.priors
    changes = {}
    if getattr(args, "pose_prior", None):
        changes["pose_prior"] = args.pose_prior
    if getattr(args, "pose_space", None):
        changes["pose_space"] = args.pose_space
        if args.pose_space == "vae_latent" and not getattr(args, "pose_prior", None):
            changes["pose_prior"] = "vae"
    if getattr(args, "no_capsules", False):
        changes["capsules"] = False
    if getattr(args, "no_bending", False):
        changes["bending"] = False
    if getattr(args, "no_gravity", False):
        changes["gravity"] = False
    pri = dataclasses.replace(pri, **changes)
    top = {"priors": pri, "threads": int(getattr(args, "threads", 0) or 0)}
    if getattr(args, "fit_local_changes", False):
        top["fixed_shape"] = ()
    if getattr(args, "hold_local_changes", False):
        from smplify.body.anny_model import LOCAL_NAMES

        top["fixed_shape"] = LOCAL_NAMES
    if getattr(args, "fix_shape", None):
        top["fixed_shape"] = tuple(n.strip() for n in args.fix_shape.split(",") if n.strip())
    if getattr(args, "no_hands", False):
        top["hands"] = False
    if getattr(args, "face", False):
        top["face"] = True
    n = getattr(args, "hypotheses", None)
    if n is not None:
        if n < 1:
            raise ConfigError(f"--hypotheses {n} must be >= 1")
        top["hypotheses"] = dataclasses.replace(cfg.hypotheses, yaws_deg=tuple(360.0 * i / n for i in range(n)),
                                                keep_yaws=min(cfg.hypotheses.keep_yaws, n))
    r = getattr(args, "retrieved", None)
    if r is not None:
        if r < 0:
            raise ConfigError(f"--retrieved {r} must be >= 0")
        top["hypotheses"] = dataclasses.replace(top.get("hypotheses", cfg.hypotheses), retrieved=int(r))
    if getattr(args, "threads", 0) and args.threads < 0:
        raise ConfigError(f"--threads {args.threads} must be >= 0 (0 = torch's default)")
    if getattr(args, "sigma", None) is not None:
        if not (math.isfinite(args.sigma) and args.sigma > 0):
            raise ConfigError(f"--sigma {args.sigma} must be a positive percentage of the person's height, e.g. 15")
        top["data"] = dataclasses.replace(cfg.data, sigma=float(args.sigma))
    if getattr(args, "max_iters", None) is not None:
        if args.max_iters < 1:
            raise ConfigError(f"--max-iters {args.max_iters} must be >= 1")
        top["stages"] = tuple(dataclasses.replace(s, max_iters=int(args.max_iters)) for s in cfg.stages)
    if getattr(args, "converge", False):
        top["optimizer"] = dataclasses.replace(cfg.optimizer, polish_iters=100)
    cfg = cfg.replace(**top)
    if getattr(args, "floor", False):
        from smplify.fitting.floor import with_floor

        cfg = with_floor(cfg, 4.0)  # docs/tuning.md, "3D cue, height, floor"
    return cfg


def _heights_arg(text: str) -> list[float]:
    """``--height 1.82`` / ``1.82,1.65``: metres, each between 0.4 and 2.7."""
    try:
        hs = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give heights in metres, e.g. --height 1.82 or 1.82,1.65") from None
    if not hs or not all(0.4 <= h <= 2.7 for h in hs):
        raise argparse.ArgumentTypeError(f"{text!r}: heights are in metres, between 0.4 and 2.7 (e.g. 1.82)")
    return hs


def _with_cli_heights(people, heights):
    """The first ``len(heights)`` people (largest first) with those heights."""
    if not heights:
        return people
    from smplify.api import with_heights

    people = list(people)
    n = min(len(heights), len(people))
    return with_heights(people, list(heights[:n]) + [None] * (len(people) - n))


def _images(inputs: list[str]) -> list[Path]:
    try:
        from smplify.cli.detect_command import collect_images

        return collect_images(inputs)
    except ImportError:  # pragma: no cover
        return [Path(s) for s in inputs]


def _write_outputs(result, image, out_dir: Path, body, args) -> dict:
    """result.json first, then npz, meshes and pictures (see :func:`smplify.io.write_fit_outputs`)."""
    from smplify.io.options import OutputOptions
    from smplify.io.outputs import write_fit_outputs

    return dict(write_fit_outputs(result, image, out_dir, body=body, options=OutputOptions.from_args(args)))


def run(args: argparse.Namespace) -> int:
    from smplify.cli.video_args import run_video_inputs, wants_video

    if wants_video(args):  # video files, quoted globs, .txt frame lists, folders with --sequence
        if getattr(args, "mask", None):
            raise ConfigError("--mask works on images only for now (video frames keep no masks); "
                              "fit the frames as images, or drop --mask")
        return run_video_inputs(args)

    from smplify.api import fit_keypoints, load_keypoints_file
    from smplify.body.registry import load_body_model
    from smplify.camera import resolve_camera
    from smplify.io.options import OutputOptions

    if args.layout and not args.keypoints:
        raise ConfigError("--layout describes a --keypoints file; give --keypoints FILE too")
    OutputOptions.from_args(args)  # a bad output flag fails before any fitting
    cfg = config_from_args(args)
    images = _images(args.inputs)
    kp_reader = _check_run_settings(args, images)  # camera flags, --keypoints path, --out: once, not once per image
    if args.keypoints and len(images) > 1 and not Path(args.keypoints).is_dir():
        print("smplify: note: one --keypoints file for several images: each image takes its own "
              "entries from it", file=sys.stderr)
    body = load_body_model(args.model)
    if getattr(args, "pose_prior", None) is None and body.name != "anny" and cfg.priors.pose_prior in ("gmm", "vae"):
        # The shipped GMM/VAE are trained on anny's rig; SMPL-family fits default to the L2 prior.
        cfg = cfg.replace(priors=dataclasses.replace(cfg.priors, pose_prior="l2"))
        print(f"smplify: note: no shipped pose prior for the {body.name} rig; using the L2 pose prior "
              f"(choose with --pose-prior l2|none)", file=sys.stderr)
    detector = None
    if not args.keypoints:
        from smplify.cli.detect_command import detector_from_args

        detector = detector_from_args(args)
    _check_mask_arg(args, detector)
    out_root = Path(args.out)
    failures = 0
    for path in images:
        try:
            t0 = time.perf_counter()
            from smplify.util.images import read_image

            image = read_image(path)
            H, W = image.shape[:2]
            cam, source = resolve_camera(W, H, focal=args.focal, fov=args.fov, intrinsics=args.intrinsics,
                                         image=str(path))
            if detector is not None:
                people = detector.detect(image, image_path=str(path))
            else:
                people = load_keypoints_file(args.keypoints, args.layout, str(path), reader=kp_reader)
            if args.mask and args.mask != "auto":
                from smplify.detectors.user_masks import attach_user_masks

                people, note = attach_user_masks(people, args.mask, path, (H, W))
                if note:
                    print(f"smplify: note: {note}", file=sys.stderr)
            t_det = time.perf_counter() - t0
            people = _with_cli_heights(people, getattr(args, "height", None))
            result = fit_keypoints(people, cam, model=body, config=cfg, image_path=str(path))
            result.timings["detect"] = t_det
            result = dataclasses.replace(result, body_model=args.model, camera_source=source)
            out_dir = out_root / path.stem
            paths = _write_outputs(result, image, out_dir, body, args)
            if args.mask and any(p.keypoints2d.mask is not None for p in result.people):
                from smplify.io.mask_png import write_mask_png

                paths["mask.png"] = write_mask_png(out_dir / "mask.png", [p.keypoints2d for p in result.people], (H, W))
            n_ok = sum(p.ok for p in result.people)
            n = len(result.people)
            dt = time.perf_counter() - t0
            if n == 0 and args.keypoints:
                print(f"no person in {args.keypoints} for {path} (no keypoint with confidence > 0) "
                      f"-> {paths.get('result.json')} (empty)")
            elif n == 0:
                print(f"no person found in {path} -> {paths.get('result.json')} (empty)")
            else:
                notes = [w for p in result.people for w in p.quality.warnings]
                extra = f"; warnings: {'; '.join(sorted(set(notes)))}" if notes else ""
                print(f"{path}: {n_ok}/{n} people fitted in {dt:.2f} s "
                      f"(camera: {result.camera_source}, f={result.camera.fx:.0f} px) -> {out_dir}{extra}")
        except OutputError:
            raise  # the output folder will not get better for the next image
        except SmplifyError as e:
            if len(images) == 1:
                raise
            msg = str(e)
            print(f"smplify: error: {msg if str(path) in msg else f'{path}: {msg}'}", file=sys.stderr)
            failures += 1
    if failures:
        print(f"smplify: {failures} of {len(images)} images failed; the others were written to {out_root}",
              file=sys.stderr)
    return 1 if failures else 0


def _check_mask_arg(args: argparse.Namespace, detector) -> None:
    """``--mask``: an existing file or folder, or ``auto`` with the bundled detector (masks on)."""
    if not args.mask:
        return
    if args.mask == "auto":
        if detector is None or not hasattr(detector, "enable_masks"):
            raise ConfigError("--mask auto takes the masks of the bundled blazepose detector; with --keypoints "
                              "or another detector give mask files: --mask FILE_OR_DIR")
        detector.enable_masks("roi+selfie")
    elif not Path(args.mask).exists():
        raise ConfigError(f"--mask {args.mask!r} does not exist; give a mask PNG, a folder of them, or 'auto'")


def _check_run_settings(args: argparse.Namespace, images: list[Path]):
    """Fail before the first image on settings that would fail every image the same way; returns
    the --keypoints reader (``None`` without --keypoints), built once for all images."""
    from smplify.camera import resolve_camera
    from smplify.io.atomic import ensure_output_dir

    if args.focal is not None or args.fov is not None or args.intrinsics is not None:
        # Validates the values; the image size only matters to where the principal point may lie.
        resolve_camera(4096, 4096, focal=args.focal, fov=args.fov, intrinsics=args.intrinsics)
    if args.layout:
        from smplify.keypoints import get_layout

        get_layout(args.layout)  # LayoutError naming the known layouts
    reader = None
    if args.keypoints:
        from smplify.api import keypoint_reader, load_keypoints_file

        reader = keypoint_reader(args.keypoints, args.layout)
        if images and Path(args.keypoints).is_file():  # one file for all images: a malformed file fails once
            load_keypoints_file(args.keypoints, args.layout, str(images[0]), reader=reader)
    ensure_output_dir(args.out)
    return reader
