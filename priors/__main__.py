"""``python -m smplify.priors SUBCOMMAND ...``: ``train`` (reproduce the weight files),
``sample`` (render prior samples / corpus frames to a PNG). Subcommands are the entries of
:data:`SUBCOMMANDS` (name -> ``main(argv) -> int``)."""

from __future__ import annotations

import sys


def _train(argv):
    from smplify.priors.train import main

    return main(argv)


def _sample(argv):
    from smplify.priors.sample_png import main

    return main(argv)


#: subcommand name -> ``main(argv: list[str]) -> int``
SUBCOMMANDS = {"train": _train, "sample": _sample}


def main(argv: list[str] | None = None) -> int:
    from smplify.errors import SmplifyError

    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in SUBCOMMANDS:
        print(f"usage: python -m smplify.priors {{{','.join(SUBCOMMANDS)}}} ...\n{__doc__}")
        return 0 if not argv or argv[0] in ("-h", "--help") else 2
    try:
        return int(SUBCOMMANDS[argv[0]](argv[1:]) or 0)
    except SmplifyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
