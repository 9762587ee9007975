"""``smplify detect IMAGE_OR_DIR ... [--detector SPEC] [--out DIR]``: 2D keypoints only.

For every image (every image file directly inside a folder argument) it writes
``DIR/<stem>_keypoints.json`` (``<stem>_<ext>`` when two inputs share a stem; OpenPose format in BODY_25 (+hands, face) converted by joint name,
with the detector's own layout in ``native_*`` fields, see
:mod:`smplify.io.openpose_writer`) and ``DIR/<stem>_keypoints.png`` with the skeletons
drawn, and prints one line per image. An image with nobody in it still gets both files (an
empty ``people`` list) and the line ``no person found in FILE``. A file that cannot be read
gets a one-line error; the other images are still processed and the exit code is 1.

:func:`add_detector_arguments` and :func:`detector_from_args` are shared with other commands.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from smplify.errors import ConfigError, InputFileError, OutputError, SmplifyError

__all__ = ["add_arguments", "run", "add_detector_arguments", "detector_from_args", "detector_options",
           "collect_images", "output_stems"]


def _pair(text: str) -> tuple[int, int]:
    parts = text.lower().replace("x", ",").split(",")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 192x256, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"input size must be positive, got {text!r}")
    return w, h


def _triple(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(p) for p in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers (R,G,B), got {text!r}")
    return vals  # type: ignore[return-value]


def add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``--detector*`` flags (shared by ``smplify detect`` and ``smplify fit``)."""
    g = parser.add_argument_group("keypoint detector")
    g.add_argument("--detector", default="blazepose", metavar="SPEC",
                   help="blazepose (default), onnx:MODEL.onnx, openpose:FILE_OR_DIR, coco:ANN.json, "
                        "mmpose:PRED.json, mpii:ANN.json, csv:FILE, npy:FILE, or a plug-in name "
                        "(see `smplify detectors`)")
    g.add_argument("--detector-layout", metavar="NAME", default=None,
                   help="keypoint layout of the source (needed for csv/npy; e.g. coco17, wholebody133)")
    g.add_argument("--detector-input-size", type=_pair, metavar="WxH", default=None,
                   help="ONNX models: network input size, overriding the model's shape and metadata")
    g.add_argument("--detector-mean", type=_triple, metavar="R,G,B", default=None,
                   help="ONNX models: per-channel mean in 0-255 pixel units")
    g.add_argument("--detector-std", type=_triple, metavar="R,G,B", default=None,
                   help="ONNX models: per-channel std in 0-255 pixel units")
    g.add_argument("--hands", action="store_true", default=None,
                   help="BlazePose: also find 21 keypoints per hand (layout blazepose33_hands)")
    g.add_argument("--detector-tta", choices=("none", "second", "flip", "flip+second"), default=None,
                   help="BlazePose: more landmark passes per person, combined (default second: a wider crop "
                        "from the first pass's points; flip+second adds mirrored crops, slower; none: one pass)")
    g.add_argument("--detector-format", choices=("simcc", "heatmap", "heatmap_udp", "yolo_pose"),
                   default=None, help="ONNX models: output decoding (default: from metadata or the output shapes; "
                                      "heatmap_udp for ViTPose)")


def detector_options(args: argparse.Namespace) -> dict:
    """The ``create_detector`` options the ``--detector*`` flags describe (``--detector-layout``
    as ``layout``); raises :class:`ConfigError` for ONNX-only flags with another detector."""
    options = {}
    for flag, key in (("detector_input_size", "input_size"), ("detector_mean", "mean"),
                      ("detector_std", "std"), ("detector_format", "format")):
        value = getattr(args, flag, None)
        if value is not None:
            options[key] = value
    spec = getattr(args, "detector", None) or "blazepose"
    if options and not (spec.lower().startswith("onnx:") or spec.lower().endswith(".onnx")):
        raise ConfigError(f"--detector-{next(iter(options)).replace('_', '-')} applies to onnx: detectors only, "
                          f"not {spec!r}")
    if getattr(args, "detector_tta", None) is not None:
        if spec.lower() != "blazepose":
            raise ConfigError(f"--detector-tta applies to the bundled blazepose detector only, not {spec!r}")
        options["tta"] = args.detector_tta
    if getattr(args, "hands", None) is not None:
        options["hands"] = args.hands
    if getattr(args, "detector_layout", None) is not None:
        options["layout"] = args.detector_layout
    return options


def detector_from_args(args: argparse.Namespace):
    """Build the detector the ``--detector*`` flags describe."""
    from smplify.detectors.registry import create_detector

    return create_detector(getattr(args, "detector", None) or "blazepose", **detector_options(args))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="IMAGE_OR_DIR",
                        help="image files, or folders whose image files are all processed")
    parser.add_argument("--out", default="smplify_detect", metavar="DIR",
                        help="output folder (default: ./smplify_detect)")
    parser.add_argument("--min-conf", type=float, default=0.0, metavar="C",
                        help="draw only points with confidence above C (the JSON keeps all)")
    add_detector_arguments(parser)
    from smplify.cli.fit_flags import add_people_arguments

    add_people_arguments(parser)


def collect_images(inputs: list[str]) -> list[Path]:
    """Image paths from files and folders (a folder's image files sorted by name)."""
    from smplify.util.images import list_images

    out: list[Path] = []
    for s in inputs:
        p = Path(s)
        if p.is_dir():
            found = list_images(p)
            if not found:
                raise InputFileError(f"folder {s!r} holds no image files (.jpg, .png, ...)")
            out += found
        else:
            out.append(p)  # missing files are reported when read, one line each
    return out


def output_stems(images: list[Path]) -> list[str]:
    """One distinct, safe output name per image (the rule: :mod:`smplify.util.out_paths`)."""
    from smplify.util.out_paths import output_names

    return output_names(images)


def _detect_one(detector, path: Path, stem: str, out_dir: Path, min_conf: float, ranking) -> str:
    import cv2

    from smplify.util.images import read_image
    from smplify.keypoints.draw import draw_keypoints
    from smplify.io.openpose_writer import atomic_write_bytes, write_openpose_json

    image = read_image(path)
    t0 = time.perf_counter()
    people = detector.detect(image, image_path=str(path))
    ms = (time.perf_counter() - t0) * 1000
    from smplify.keypoints.ranking import rank_people

    people = rank_people(people, image.shape[1], image.shape[0], ranking).people
    from smplify.util.out_paths import inside

    json_path = inside(out_dir, out_dir / f"{stem}_keypoints.json")
    png_path = inside(out_dir, out_dir / f"{stem}_keypoints.png")
    h, w = image.shape[:2]
    write_openpose_json(json_path, people, extra={"image": path.name, "image_size": [w, h],
                                                  "detector": getattr(detector, "name", type(detector).__name__)})
    ok, png = cv2.imencode(".png", draw_keypoints(image, people, min_conf=min_conf))
    if ok:
        atomic_write_bytes(png_path, png.tobytes())
    if not people:
        return f"no person found in {path} -> {json_path} (empty), {png_path}"
    layouts = ", ".join(sorted({p.layout for p in people}))
    n = len(people)
    return (f"{path}: {n} {'person' if n == 1 else 'people'} ({layouts}, {ms:.0f} ms) "
            f"-> {json_path}, {png_path}")


def run(args: argparse.Namespace) -> int:
    images = collect_images(args.inputs)
    detector = detector_from_args(args)
    from smplify.cli.fit_flags import ranking_from_args

    ranking = ranking_from_args(args)
    out_dir = Path(args.out)
    from smplify.util.atomic import ensure_output_dir

    ensure_output_dir(out_dir)  # an unwritable --out fails once, before the first image
    failed = 0
    for path, stem in zip(images, output_stems(images)):
        try:
            print(_detect_one(detector, path, stem, out_dir, args.min_conf, ranking), flush=True)
        except OutputError:
            raise  # the output folder will not get better for the next image
        except SmplifyError as e:
            if len(images) == 1 or getattr(args, "debug", False):
                raise
            failed += 1
            print(f"smplify: error: {e}", file=sys.stderr, flush=True)
    if failed:
        print(f"smplify: {failed} of {len(images)} images failed; the others were written to {out_dir}",
              file=sys.stderr)
        return 1
    return 0
