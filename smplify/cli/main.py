"""`smplify` console script: wires the commands, catches user errors once, exits non-zero.

Each command lives in its own module ``smplify/cli/<name>_command.py`` exposing
``add_arguments(parser)`` and ``run(args) -> int``. ``smplify PATH ...`` (no command word) means
``smplify fit PATH ...``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from smplify.errors import SmplifyError

__all__ = ["main", "COMMANDS"]

# command -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "fit": ("smplify.cli.fit_command", "fit 3D bodies to images, videos or frame folders (default)"),
    "detect": ("smplify.cli.detect_command", "detect 2D keypoints only, write OpenPose JSON and a PNG"),
    "detectors": ("smplify.cli.detectors_command", "list the available keypoint detectors"),
    "cache": ("smplify.cli.cache_command", "build or inspect the body-model cache"),
    "register": ("smplify.cli.register_command", "fit a body to a 3D scan, point cloud or depth image"),
}


def _command_module(name: str):
    return importlib.import_module(COMMANDS[name][0])


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage block is in ``--help``)."""

    def error(self, message: str):  # noqa: D102 - argparse API
        self.exit(2, f"{self.prog}: error: {message}; see '{self.prog} --help'\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="smplify",
        description="Fit 3D bodies to people in photos and videos (SMPLify-style, CPU-friendly).",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
        try:
            _command_module(name).add_arguments(p)
        except ModuleNotFoundError as e:  # a command whose module has not landed yet
            if e.name != module:
                raise
            p.set_defaults(_missing=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((a for a in argv if not a.startswith("-")), None)
    if first is not None and first not in COMMANDS:
        argv.insert(argv.index(first), "fit")
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    debug = args.debug or os.environ.get("SMPLIFY_DEBUG") == "1"
    if getattr(args, "_missing", None):
        print(f"smplify: error: the '{args.command}' command is not available in this build", file=sys.stderr)
        return 2
    try:
        return int(_command_module(args.command).run(args) or 0)
    except SmplifyError as e:
        if debug:
            raise
        print(f"smplify: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("smplify: interrupted; results finished so far are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
