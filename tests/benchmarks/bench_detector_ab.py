"""Speed of this checkout's default detector against another revision's, in one process.

    python tests/benchmarks/bench_detector_ab.py --base main [--repeats 5] [--threads 1]

As ``bench_fit_ab.py`` does, the other revision is checked out with ``git worktree`` and loaded
as ``smplify_base``; both run ``BlazePoseDetector()`` with default settings (what ``smplify``
runs on a photo) on the same images, alternately, the order swapped every repeat. Images: the
skier (``samples/skier.jpg``) and, where ``../shared`` is present, the shared COCO and MPII
photos. Prints each side's median ms per image and the median per-image ratio (this / base).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fit_ab import ROOT, _base_package  # noqa: E402

SHARED = ROOT / ".." / "shared" / "data" / "images"


def _images() -> list:
    paths = [ROOT / "samples" / "skier.jpg"]
    for sub in ("coco", "mpii"):
        paths += sorted((SHARED / sub).glob("*.jpg"))
    return [(p.name, cv2.imread(str(p))) for p in paths]


def _compare(args) -> int:
    from smplify_base.detectors.blazepose import BlazePoseDetector as Base  # type: ignore

    from smplify.detectors.blazepose import BlazePoseDetector as Ours

    dets = {"this": Ours(num_threads=args.threads), "base": Base(num_threads=args.threads)}
    images = _images()
    for det in dets.values():
        det.detect(images[0][1])  # warm-up
    times = {k: {n: [] for n, _ in images} for k in dets}
    for r in range(args.repeats):
        order = ("this", "base") if r % 2 == 0 else ("base", "this")
        for name, img in images:
            for k in order:
                t = time.perf_counter()
                dets[k].detect(img)
                times[k][name].append(1e3 * (time.perf_counter() - t))
    per = {k: [statistics.median(v) for v in times[k].values()] for k in dets}
    ratios = [a / b for a, b in zip(per["this"], per["base"])]
    print(f"default BlazePoseDetector, {len(images)} images x {args.repeats} repeats, {args.threads} thread(s)")
    print(f"this checkout: median {statistics.median(per['this']):.1f} ms/image; base {args.base}: "
          f"{statistics.median(per['base']):.1f} ms/image; median ratio this/base {statistics.median(ratios):.3f} "
          f"(per image {[round(x, 2) for x in ratios]})")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="main", help="the git revision to compare against")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="smplify_ab_") as d:
        tmp = Path(d)
        try:
            sys.path.insert(0, str(_base_package(args.base, tmp)))
            return _compare(args)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp / "tree")],
                           capture_output=True)
            subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)


if __name__ == "__main__":
    sys.exit(main())
