"""Speed of this checkout's fitter against another revision's, fit for fit in one process.

This host's speed swings by up to 1.6x within minutes, so two benchmark runs of different code,
one after the other, do not compare. Here both versions live in one process: the other revision
is checked out with ``git worktree`` into a temporary folder, its package is copied as
``smplify_base`` (imports rewritten; ``detectors/`` and ``priors/`` mapped in as the install
does), and the two fit the same people alternately (the order swapped every repeat). Prints each
input's median seconds per fit and the median of the per-pair ratios (this checkout / the other).

    python tests/benchmarks/bench_fit_ab.py --base HEAD~3 [--repeats 8] [--set PATH=VALUE ...]

Inputs: the skier's BlazePose keypoints (``samples/skier.jpg``) and three synthetic COCO-17+feet
people (``bench_fit_synthetic.make_scenes``). Default settings on both sides unless ``--set``
(applied to this checkout only).
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]


def _base_package(rev: str, tmp: Path) -> Path:
    """``rev`` checked out under ``tmp`` and its package copied as ``tmp/pkg/smplify_base``."""
    tree = tmp / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(tree), rev],
                   check=True, capture_output=True)
    dst = tmp / "pkg" / "smplify_base"
    shutil.copytree(tree / "smplify", dst)
    shutil.copytree(tree / "detectors", dst / "detectors")
    shutil.copytree(tree / "priors", dst / "priors")
    dotted = re.compile(r"\bsmplify(?=\.[A-Za-z_])")            # smplify.x, also in strings
    bare = re.compile(r"\b(import|from) smplify\b(?!\.)")         # import smplify / from smplify import
    for f in dst.rglob("*.py"):
        text = bare.sub(r"\1 smplify_base", dotted.sub("smplify_base", f.read_text()))
        f.write_text(text)
    return dst.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, help="the git revision to compare against (e.g. HEAD~3)")
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="FitConfig override for this checkout only (repeatable)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="smplify_ab_") as d:
        tmp = Path(d)
        try:
            try:
                sys.path.insert(0, str(_base_package(args.base, tmp)))
            except subprocess.CalledProcessError as e:
                print(f"cannot check out {args.base!r}: {e.stderr.decode().strip()}", file=sys.stderr)
                return 2
            return _compare(args)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp / "tree")],
                           capture_output=True)
            subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)


def _compare(args) -> int:
    import smplify_base.body.registry as base_registry  # type: ignore
    import smplify_base.fitting.config as base_config  # type: ignore
    import smplify_base.fitting.fitter as base_fitter  # type: ignore
    import smplify_base.keypoints as base_keypoints  # type: ignore

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_fit_synthetic as syn

    import smplify.body.registry as registry
    import smplify.fitting.config as config
    import smplify.fitting.fitter as fitter
    import smplify.keypoints as keypoints
    from smplify.camera import resolve_camera
    from smplify.util.images import read_image
    from smplify.detectors.registry import create_detector

    body, base_body = registry.load_body_model("anny"), base_registry.load_body_model("anny")
    img = read_image(ROOT / "samples" / "skier.jpg")
    det = create_detector("blazepose").detect(img, image_path="skier.jpg")[0]
    inputs = [("skier blazepose33", det.layout, det.xy, det.conf, resolve_camera(img.shape[1], img.shape[0])[0])]
    sc = syn.make_scenes(body, 3, 0)
    inputs += [(f"synthetic {i}", "coco17_feet", sc["xy"][i], np.ones(23, np.float32), sc["cams"][i]) for i in range(3)]
    cfg = config.apply_overrides(config.FitConfig(threads=1), args.set)
    base_cfg = base_config.FitConfig(threads=1)
    print(f"this checkout against {args.base}, {args.repeats} interleaved repeats per input"
          f"{' (this side: ' + ' '.join(args.set) + ')' if args.set else ''}")
    ratios = []
    for label, layout, xy, conf, cam in inputs:
        sides = {"base": (base_fitter, base_body, base_keypoints.Keypoints2D(layout, xy, conf), base_cfg),
                 "this": (fitter, body, keypoints.Keypoints2D(layout, xy, conf), cfg)}
        times = {"base": [], "this": []}
        for fit, b, kp, c in sides.values():
            fit.fit_people(b, [kp], cam, c)  # warm-up
        for r in range(args.repeats):
            for side in (("base", "this") if r % 2 == 0 else ("this", "base")):
                fit, b, kp, c = sides[side]
                t0 = time.perf_counter()
                fit.fit_people(b, [kp], cam, c)
                times[side].append(time.perf_counter() - t0)
        pair = [t / b for b, t in zip(times["base"], times["this"])]
        ratios += pair
        print(f"  {label:<20} {args.base}: {statistics.median(times['base']):.3f} s/fit, this: "
              f"{statistics.median(times['this']):.3f} s/fit, x{statistics.median(pair):.3f}")
    q1, q3 = np.percentile(ratios, [25, 75])
    print(f"  all {len(ratios)} pairs: x{statistics.median(ratios):.3f} the time (quartiles {q1:.3f}-{q3:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
