"""Video flags of ``smplify fit`` and the call that runs a video input.

``smplify/cli/fit_command.py`` adds these flags with :func:`add_video_arguments` and, when
:func:`wants_video` says its inputs are videos (video files, quoted globs, ``.txt`` frame lists,
or folders given with ``--sequence``), hands over to :func:`run_video_inputs`::

    if wants_video(args):
        return run_video_inputs(args)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_video_arguments", "run_video_inputs", "is_video_input", "wants_video"]


def is_video_input(spec: str) -> bool:
    from smplify.video.inputs import is_video_input as _is

    return _is(spec)


def wants_video(args: argparse.Namespace) -> bool:
    """True when ``args.inputs`` are to be fitted as sequences: any video file, quoted glob or
    ``.txt`` list, or folders with ``--sequence`` (a plain folder stays a folder of photos)."""
    import os

    for s in args.inputs:
        if os.path.isdir(s):
            if getattr(args, "sequence", False):
                return True
        elif is_video_input(s):
            return True
    return False


def add_video_arguments(parser: argparse.ArgumentParser) -> None:
    """``--sequence --every --start --end --window --workers --ray --no-overlay --overlay-scale
    --detect-every``."""
    g = parser.add_argument_group("videos (a video file, a frame folder, a quoted glob or a .txt list of frames)")
    g.add_argument("--sequence", action="store_true",
                   help="fit a folder of images as the frames of one video (tracking, smooth motion)")
    g.add_argument("--every", type=int, default=1, metavar="N", help="fit every N-th frame (default 1)")
    g.add_argument("--start", type=int, default=0, metavar="FRAME", help="first frame (0-based, default 0)")
    g.add_argument("--end", type=int, default=None, metavar="FRAME", help="stop before this frame (default: the end)")
    g.add_argument("--window", type=int, default=20, metavar="N",
                   help="frames fitted together (one shape, smooth motion; default 20)")
    g.add_argument("--workers", type=int, default=1, metavar="N", help="processes for several videos (default 1)")
    g.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="shard the videos over a Ray cluster ('auto', 'ray://host:10001'; needs smplify[ray])")
    g.add_argument("--no-overlay", action="store_true", help="do not write overlay.mp4")
    g.add_argument("--overlay-scale", type=float, default=0.5, metavar="S",
                   help="overlay.mp4 size relative to the video (default 0.5)")
    g.add_argument("--detect-every", type=int, default=10, metavar="N",
                   help="BlazePose's person detector on every N-th frame and where a person is lost; "
                        "between, each person is found from the last frame's landmarks (default 10; "
                        "1: every frame)")


def _kwargs(args: argparse.Namespace) -> dict:
    from smplify.cli.detect_command import detector_options
    from smplify.cli.fit_flags import config_from_args, ranking_from_args
    from smplify.io.options import OutputOptions

    from smplify.api import detector_options_for

    det, model = getattr(args, "detector", None) or "blazepose", getattr(args, "model", "anny")
    # as for photos: BlazePose finds the hands and the face mesh for a model with fingers and a face
    opts = detector_options_for(model, det, detector_options(args), hands=not getattr(args, "no_hands", False),
                                face=not getattr(args, "no_face", False))
    return {"detector": det, "detector_options": opts,
            "model": model, "every": args.every, "start": args.start, "end": args.end,
            "window": args.window, "focal": getattr(args, "focal", None), "fov": getattr(args, "fov", None),
            "intrinsics": getattr(args, "intrinsics", None), "config": config_from_args(args),
            "ranking": ranking_from_args(args),
            "overlay": not args.no_overlay, "overlay_scale": args.overlay_scale,
            "renderer": getattr(args, "renderer", None) or OutputOptions.renderer,
            "video_codec": getattr(args, "video_codec", None) or "auto", "detect_every": args.detect_every}


def run_video_inputs(args: argparse.Namespace) -> int:
    """Fit every video input of ``args.inputs``; ``DIR/<name>/`` each. Returns the exit code."""
    from smplify.video.parallel import fit_videos, fit_videos_ray

    if getattr(args, "keypoints", None):
        from smplify.errors import ConfigError

        raise ConfigError(f"--keypoints {args.keypoints!r} is for photos; a video's frames take their keypoints "
                          "from a detector: give per-frame files with --detector openpose:DIR (or coco:FILE)")
    kw = _kwargs(args)
    out = Path(getattr(args, "out", "smplify_out"))
    if args.ray:
        results = fit_videos_ray(args.inputs, out, address=args.ray, **kw)
    else:
        results = fit_videos(args.inputs, out, workers=args.workers, **kw)
    bad = [r for r in results if "error" in r]
    for r in bad:
        print(f"smplify: error: {_error_line(r['source'], r['error'])}", file=sys.stderr)
    if len(results) > 1:
        for r in results:
            if "error" not in r:
                print(f"{r['source']}: {r['frames']} frames, {len(r['tracks'])} tracks, {r['errors']} frame errors "
                      f"-> {r['out_dir']}")
    partial = [r for r in results if "error" not in r and r.get("errors")]
    for r in partial:
        print(f"smplify: error: {_frame_errors_line(r)}", file=sys.stderr)
    return 1 if bad or partial else 0


def _error_line(source: str, error: str) -> str:
    """``"SOURCE: message"`` without a smplify error's class name and without naming SOURCE twice."""
    import re

    from smplify import errors

    m = re.match(r"(\w+): (.*)", error, re.S)
    if m and m.group(1) in errors.__all__:
        error = m.group(2)
    return error if str(source) in error else f"{source}: {error}"


def _frame_errors_line(summary: dict) -> str:
    """One line for a video whose run finished with some frames failed (listed in errors.json)."""
    import json

    n, total, out_dir = summary["errors"], summary.get("frames", "?"), Path(summary["out_dir"])
    first = ""
    try:
        e = json.loads((out_dir / "errors.json").read_text(encoding="utf-8"))[0]
        first = f" (first: frame {e['frame']}, {e['stage']}: {e['message']})"
    except (OSError, ValueError, LookupError, TypeError):
        pass
    return (f"{summary['source']}: {n} of {total} frames failed{first}; they are listed in "
            f"{out_dir / 'errors.json'}, the other frames' results were written; fix or drop those frames")
