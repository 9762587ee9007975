"""`smplify` console script: wires the commands, catches user errors once, exits non-zero.

Each command lives in its own module ``smplify/cli/<name>_command.py`` exposing
``add_arguments(parser)`` and ``run(args) -> int``. ``smplify PATH ...`` (no command word) means
``smplify fit PATH ...``; options may come before, between or after the inputs
(``smplify --out o/ a.jpg b.jpg`` and ``smplify a.jpg --out o/ b.jpg`` are the same run).
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import os
import re
import sys
import time

from smplify.errors import SmplifyError

__all__ = ["main", "console", "COMMANDS", "build_parser", "command_parser"]

# command -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "fit": ("smplify.cli.fit_command", "fit 3D bodies to images, videos or frame folders (default)"),
    "detect": ("smplify.cli.detect_command", "detect 2D keypoints only, write OpenPose JSON and a PNG"),
    "detectors": ("smplify.cli.detectors_command", "list the available keypoint detectors"),
    "cache": ("smplify.cli.cache_command", "build or inspect the body-model cache"),
    "register": ("smplify.cli.register_command", "fit a body to a 3D scan, point cloud or depth image"),
}
_GLOBAL_FLAGS = ("--debug",)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage block is in ``--help``), with a
    suggestion for a mistyped option."""

    def error(self, message: str):  # noqa: D102 - argparse API
        hint = _suggestion(self, message)
        self.exit(2, f"{self.prog}: error: {message}{hint}; see '{self.prog} --help'\n")


def _suggestion(parser: argparse.ArgumentParser, message: str) -> str:
    m = re.match(r"unrecognized arguments: (.*)", message)
    if not m:
        return ""
    known = [s for a in parser._actions for s in a.option_strings if s.startswith("--")]
    for word in m.group(1).split():
        flag = word.split("=", 1)[0]
        if flag.startswith("-"):
            close = difflib.get_close_matches(flag, known, n=1, cutoff=0.6)
            if close:
                return f" (did you mean {close[0]}?)"
    return ""


def command_parser(name: str) -> argparse.ArgumentParser:
    """The parser of one command (``smplify <name> ...``)."""
    module, help_ = COMMANDS[name]
    p = _Parser(prog=f"smplify {name}" if name != "fit" else "smplify", description=help_)
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    try:
        importlib.import_module(module).add_arguments(p)
    except ModuleNotFoundError as e:  # a command whose module has not landed yet
        if e.name != module:
            raise
        p.set_defaults(_missing=module)
    p.set_defaults(command=name)
    return p


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser: ``--version``, ``--help`` and the command words."""
    from smplify import __version__

    parser = _Parser(prog="smplify", add_help=False, formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="Fit 3D bodies to people in photos and videos (SMPLify-style, CPU-friendly).",
                     epilog="commands (the command word may be left out for fit):\n" + "\n".join(
                         f"  {n:<10} {h}" for n, (_, h) in COMMANDS.items()))
    parser.add_argument("-h", "--help", action="store_true", help="show this help and the fit options")
    parser.add_argument("--version", action="version", version=f"smplify {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("command", nargs="?", choices=list(COMMANDS), metavar="COMMAND")
    return parser


def _split(argv: list[str]) -> tuple[str | None, list[str], list[str]]:
    """``(command, leading global flags, the command's own arguments)``; ``None`` for the top-level
    ``--help`` / ``--version`` / nothing."""
    lead = []
    while argv and argv[0] in _GLOBAL_FLAGS:
        lead.append(argv.pop(0))
    if not argv or argv[0] in ("-h", "--help", "--version"):
        return None, lead, argv
    if argv[0] in COMMANDS:
        return argv[0], lead, argv[1:]
    return "fit", lead, argv


def _top_help() -> str:
    fit = command_parser("fit").format_help().split("\n", 1)[1]  # the fit options, without its usage line
    return build_parser().format_help() + "\nfit options (smplify [fit] INPUT... [options]):\n" + fit


def parse(argv: list[str]) -> argparse.Namespace | None:
    """Parse a command line; ``None`` when only the top-level help was asked for (it is printed)."""
    name, lead, rest = _split(list(argv))
    if name is None:
        if rest[:1] == ["--version"]:
            build_parser().parse_args(rest)  # prints the version and exits
        print(_top_help())
        return None
    p = command_parser(name)
    has_sub = any(isinstance(a, argparse._SubParsersAction) for a in p._actions)
    args = p.parse_args(rest) if has_sub else p.parse_intermixed_args(rest)
    args.debug = args.debug or bool(lead)
    return args


def main(argv: list[str] | None = None) -> int:
    t0 = time.perf_counter()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse(argv)
    if args is None:
        return 0 if argv else 2
    args.started = t0  # --timings counts from here
    debug = args.debug or os.environ.get("SMPLIFY_DEBUG") == "1"
    if getattr(args, "_missing", None):
        print(f"smplify: error: the '{args.command}' command is not available in this build", file=sys.stderr)
        return 2
    try:
        return int(importlib.import_module(COMMANDS[args.command][0]).run(args) or 0)
    except SmplifyError as e:
        if debug:
            raise
        print(f"smplify: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("smplify: interrupted; results finished so far are kept", file=sys.stderr)
        return 130


def console() -> None:
    """The ``smplify`` console script: :func:`main`, then a quick exit.

    Once ``main`` returns every output file is closed and in place; the interpreter's own
    teardown of torch would add up to 1.4 s of nothing to every process (measured at load 4 on
    2 cores), so the script flushes its streams and leaves at once. Ray keeps its own exit hooks.
    """
    rc = main()
    if "ray" in sys.modules:
        sys.exit(rc)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


if __name__ == "__main__":
    console()
