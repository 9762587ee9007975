"""``smplify detectors``: list the keypoint detectors this installation offers, one line each."""

from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--names", action="store_true", help="print only the names / spec forms")


def run(args: argparse.Namespace) -> int:
    from smplify.detectors.registry import DEFAULT_DETECTOR, available_detectors

    dets = available_detectors()
    if args.names:
        for name in dets:
            print(name)
        return 0
    width = max(len(n) for n in dets)
    for name, desc in dets.items():
        mark = " (default)" if name == DEFAULT_DETECTOR else ""
        print(f"{name:<{width}}  {desc}{mark}")
    print("\nuse one with --detector SPEC, e.g. `smplify detect photo.jpg --detector coco:ann.json`; "
          "plug-ins register in the 'smplify.detectors' entry-point group")
    return 0
