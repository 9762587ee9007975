"""``smplify register INPUT``: fit a body to a 3D scan, point cloud or depth image.

A folder (or several inputs) is a sequence with one shape. Thin: parse, call
:func:`smplify.register.register_scan` / :func:`smplify.register.register_sequence`, print.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help="scan file (PLY, OBJ, GLB, OFF, STL, XYZ, PTS, NPY), depth image (PNG16, EXR, "
                             "NPY; needs --intrinsics), or a folder / several files as a sequence")
    parser.add_argument("--out", "-o", required=True, help="output folder")
    parser.add_argument("--units", choices=("m", "cm", "mm"), help="the scan's unit (default: detected)")
    parser.add_argument("--up", choices=("+x", "-x", "+y", "-y", "+z", "-z"),
                        help="the scan's up axis (default: estimated)")
    parser.add_argument("--intrinsics", help="depth camera fx,fy,cx,cy in pixels")
    parser.add_argument("--depth-unit", type=float, help="metres per stored depth unit (default: mm for "
                        "integer images, m for float)")
    parser.add_argument("--landmarks", default="auto",
                        help="auto (render, detect, triangulate), off, or a landmark file (JSON/CSV)")
    parser.add_argument("--detail", choices=("off", "offsets"), default="off",
                        help="offsets: SMPL+D per-vertex offsets in the rest pose")
    parser.add_argument("--body", default="anny", help="anny, or smpl:PATH / smplh:PATH / smplx:PATH")
    parser.add_argument("--no-report", action="store_true", help="do not write report.png")


def run(args: argparse.Namespace) -> int:
    from smplify.register import RegisterConfig, register_scan, register_sequence
    from smplify.register.sequence import list_sequence

    cfg = RegisterConfig(body=args.body, landmarks=args.landmarks, detail=args.detail)
    inputs = [Path(p) for p in args.inputs]
    if len(inputs) == 1 and inputs[0].is_dir():
        inputs = list_sequence(inputs[0])
    if len(inputs) == 1:
        r = register_scan(inputs[0], out=args.out, config=cfg, units=args.units, up=args.up,
                          intrinsics=args.intrinsics, depth_unit=args.depth_unit, report=not args.no_report)
        m = r.metrics
        extra = f", with detail {m['scan_to_fit_detail']['mean']} mm" if "scan_to_fit_detail" in m else ""
        print(f"{inputs[0]}: scan-to-fit {m['scan_to_fit']['mean']} mm{extra} "
              f"({r.timings.get('total', 0):.1f} s) -> {args.out}")
        for w in r.warnings:
            print(f"  note: {w}")
        return 0
    from smplify.io.atomic import atomic_save_npz, atomic_write_text, ensure_output_dir

    seq = register_sequence(inputs, config=cfg, units=args.units, up=args.up)
    out = ensure_output_dir(args.out)
    atomic_save_npz(out / "sequence.npz", {**seq.params, "vertices": seq.vertices.astype("float32")})
    atomic_write_text(out / "sequence.json", json.dumps({"frames": [str(p) for p in inputs],
                                                          "timings": seq.timings, "first": seq.first.to_dict()},
                                                         indent=1))
    print(f"{len(inputs)} scans registered with one shape ({seq.timings['total']:.1f} s) -> {out}")
    return 0
