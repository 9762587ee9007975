"""Speed of the fitter (issue 5 acceptance: single person, fit only, warm, <= 1.0 s median).

1. One person per image, the default settings (4 yaws x mean pose + 4 retrieved corpus starts,
   8 problems in one batch): median wall time over ``--repeats`` fits, and the split by stage. Inputs: the
   skier's BlazePose keypoints (``samples/skier.jpg``, when the detector is installed) and
   synthetic COCO-17+feet keypoints of corpus poses.
2. ``--batch 16``: 16 independent images as one batch against the same 16 one by one
   (seconds per image and median 2D error), to show the per-problem convergence of the batched
   L-BFGS.

    python tests/benchmarks/bench_fit_speed.py [--repeats 10] [--batch 16] [--threads 1]
        [--set PATH=VALUE ...] [--against PATH=VALUE ... | --compare-depth-search]

``--against`` times a second configuration (the first plus its overrides) interleaved with the
first, fit for fit, and prints the ratio: on a noisy host only such ratios are comparable.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]


def _median_split(runs: list[dict]) -> str:
    keys = [k for k in runs[0] if k not in ("total", "outputs", "cpu")]
    return ", ".join(f"{k} {statistics.median(r.get(k, 0.0) for r in runs):.3f}" for k in keys)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--compare-depth-search", action="store_true",
                    help="also time the same fits without the limb depth search, interleaved, and print the ratio")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="FitConfig override, e.g. hypotheses.depth_search=4 (repeatable)")
    ap.add_argument("--against", action="append", default=[], metavar="PATH=VALUE",
                    help="time a second config (the first plus these overrides) interleaved with the first "
                         "and print the ratio (repeatable)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_fit_synthetic as syn

    from smplify.body.registry import load_body_model
    from smplify.fitting.config import FitConfig, apply_overrides
    from smplify.fitting.fitter import fit_people, fit_selected
    from smplify.keypoints import Keypoints2D

    body = load_body_model("anny")
    cfg = apply_overrides(FitConfig(threads=args.threads), args.set)
    inputs = []
    try:
        from smplify.camera import resolve_camera
        from smplify.util.images import read_image
        from smplify.detectors.registry import create_detector

        img = read_image(ROOT / "samples" / "skier.jpg")
        people = create_detector("blazepose").detect(img, image_path="skier.jpg")
        if people:
            inputs.append(("skier blazepose33", people[:1], resolve_camera(img.shape[1], img.shape[0])[0]))
    except Exception as e:  # noqa: BLE001
        print(f"(skier input skipped: {e})")
    sc = syn.make_scenes(body, max(args.batch, 1), 0)
    kps = [Keypoints2D("coco17_feet", sc["xy"][i], np.ones(23, np.float32)) for i in range(len(sc["cams"]))]
    inputs.append(("synthetic coco17_feet", kps[:1], sc["cams"][0]))
    hc = cfg.hypotheses
    print(f"speed benchmark: {args.threads} thread(s), {args.repeats} warm repeats, "
          f"{'settings ' + ' '.join(args.set) if args.set else 'default settings'} "
          f"({len(hc.yaws_deg)} yaws x mean pose + {hc.retrieved} retrieved corpus starts, one batch)")
    import dataclasses

    other, other_label = None, ""
    if args.compare_depth_search:
        other = cfg.replace(hypotheses=dataclasses.replace(hc, depth_search=0, final_flips=0))
        other_label = "without the limb depth search"
    if args.against:
        other, other_label = apply_overrides(cfg, args.against), "with " + " ".join(args.against)
    for label, people, cam in inputs:
        fit_people(body, people, cam, cfg)  # warm-up
        if other is not None:
            fit_people(body, people, cam, other)
        runs, base = [], []
        for _ in range(args.repeats):
            for c, out in ((cfg, runs), (other, base)) if other is not None else ((cfg, runs),):
                t0, c0 = time.perf_counter(), time.process_time()
                r = fit_people(body, people, cam, c)
                t = dict(r.timings)
                t["wall"] = time.perf_counter() - t0
                t["cpu"] = time.process_time() - c0  # this process's CPU time: robust to a busy host
                out.append(t)
        med = statistics.median(r["wall"] for r in runs)
        cpu = statistics.median(r["cpu"] for r in runs)
        print(f"  {label:<24} median {med:.3f} s/fit (min {min(r['wall'] for r in runs):.3f}, CPU {cpu:.3f})  stages: "
              f"{_median_split(runs)}")
        if base:
            mb = statistics.median(r["wall"] for r in base)
            print(f"    {other_label}: median {mb:.3f} s/fit (min {min(r['wall'] for r in base):.3f}), "
                  f"x{mb / med:.2f} the time (interleaved)  stages: {_median_split(base)}")
    if args.batch > 1:
        n = args.batch
        t0 = time.perf_counter()
        one = [fit_people(body, [kps[i]], sc["cams"][i], cfg).people[0] for i in range(n)]
        t_one = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        sel = fit_selected(body, kps[:n], sc["cams"][:n], cfg)
        t_b = (time.perf_counter() - t0) / n
        from smplify.camera import project_points

        with torch.no_grad():
            out = body(**sel.params, layout="coco17_feet")
        K = torch.stack([c.K_tensor() for c in sc["cams"][:n]])
        e_b = np.median(np.linalg.norm(project_points(out.keypoints, K).numpy() - sc["xy"][:n], axis=-1))
        e_one = np.median([p.quality.reproj_median_px for p in one])
        print(f"  {n} images one by one: {t_one:.3f} s/image, median 2D error {e_one:.2f} px")
        print(f"  {n} images as one batch: {t_b:.3f} s/image, median 2D error {e_b:.2f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
