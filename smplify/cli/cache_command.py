"""``smplify cache build | info``: build or inspect the anny body-model cache.

``build`` runs anny's own one-time build if needed (about two minutes, ~780 MB in anny's cache
folder), then writes our compact float32 cache (~40 MB; folders: :mod:`smplify.body.anny_cache`)
and deletes the anny data it made (``--keep-anny-data`` keeps it). ``--prune`` deletes anny's
large intermediate files also when they were there before (anny rebuilds them if used directly).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="cache_action", metavar="ACTION")
    b = sub.add_parser("build", help="build the anny model data and our compact cache (once)")
    b.add_argument("--force", action="store_true", help="rebuild our cache even if it is valid")
    b.add_argument("--prune", action="store_true",
                   help="afterwards delete anny's large intermediate files (~780 MB) from its cache folder, "
                        "also when they were there before")
    b.add_argument("--keep-anny-data", action="store_true",
                   help="keep the model data anny builds (~780 MB; deleted by default once our cache is written)")
    sub.add_parser("info", help="print the cache paths and sizes")


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.is_dir() else 0


def _mb(n: int) -> str:
    return f"{n / 1e6:.0f} MB"


def run(args: argparse.Namespace) -> int:
    from smplify.body import anny_cache as ac
    from smplify.errors import ModelFileError

    action = getattr(args, "cache_action", None) or "info"
    ours, theirs = ac.cache_path(), ac.anny_cache_dir()
    if action == "info":
        state = "missing"
        if ours.is_file():
            try:
                ac.load_cache(ours)
                state = "ok"
            except ModelFileError as e:
                state = f"unusable: {e}"
        print(f"smplify anny cache: {ours}  {_mb(_size(ours))}  ({state})")
        print(f"anny's own cache:   {theirs}  {_mb(_size(theirs))}")
        return 0
    t = time.perf_counter()
    valid = False
    if ours.is_file() and not args.force:
        try:
            ac.load_cache(ours)
            valid = True
        except ModelFileError as e:
            print(f"smplify: {e}; rebuilding")
    if valid:
        print(f"smplify: anny cache {ours} is already built ({_mb(_size(ours))}); use --force to rebuild")
    else:
        print(f"smplify: building the anny body model cache {ours} "
              f"(about two minutes the first time, when anny builds its own data in {theirs})", flush=True)
        ac.build_locked(ours, keep_anny_data=args.keep_anny_data or None, force=True)
        t1 = time.perf_counter()
        ac.load_cache(ours)
        print(f"smplify: cache ready in {t1 - t:.1f} s; warm load {time.perf_counter() - t1:.2f} s")
    if args.prune:
        freed = ac.prune_anny_cache()
        print(f"smplify: pruned anny's intermediate files, freed {_mb(freed)} in {theirs}")
    return 0
