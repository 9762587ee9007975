"""Person masks of the bundled detector against COCO's annotated person polygons.

    python tests/benchmarks/bench_masks.py [--draw DIR] [--threads N]

Needs ``../shared`` (evaluation-only COCO photos, 14 annotated people; skips without it). For
each mask source it prints the IoU of each annotated person's polygon mask with the mask of the
detected person matched to them (Hungarian assignment on keypoint OKS; a missed person counts
IoU 0), the median over the 14, and the ms per image the masks add (measured inside each
detect call, as the share of its time spent on masks, so the host's load swings cancel). Sources:

- ``roi``: BlazePose's landmark-model segmentation of each person's ROI, overlaps resolved by
  the highest probability;
- ``roi+selfie``: the mean of that and the selfie segmentation of the same ROI crop;
- ``selfie-image``: the selfie segmentation of the whole (letterboxed) image, split between the
  people by the ``roi`` masks' ownership (a comparison only, not offered by the detector).

``--draw DIR`` writes the masks over the images (never commit drawings of evaluation images).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from smplify.detectors.blazepose import BlazePoseDetector
from smplify.detectors.blazepose_roi import Roi
from smplify.detectors.person_masks import SelfieSegmenter, roi_map_to_image
from smplify.keypoints import PersonMask, get_layout

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
COCO_SIGMAS = np.array([.26, .25, .25, .35, .35, .79, .79, .72, .72, .62, .62, 1.07, 1.07, .87, .87,
                        .89, .89]) / 10.0


def polygon_mask(segmentation: list, size: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` bool mask of COCO polygons (pixel centres inside)."""
    m = np.zeros(size, np.uint8)
    for poly in segmentation:
        pts = np.asarray(poly, np.float64).reshape(-1, 2) - 0.5  # COCO: pixel corners; cv2: centres
        cv2.fillPoly(m, [np.round(pts * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
    return m.astype(bool)


def oks(pred, gt, vis, area):
    if not vis.any():
        return 0.0
    e = ((pred - gt) ** 2).sum(1) / (2.0 * max(area, 1.0) * (2 * COCO_SIGMAS) ** 2)
    return float(np.exp(-e)[vis].mean())


def match(people, anns, masks_gt):
    """GT index -> person index, by OKS (or by mask IoU with the ``roi`` mask for GT people
    without keypoints)."""
    coco = get_layout("coco17").joints
    cost = np.ones((len(anns), len(people)))
    for i, a in enumerate(anns):
        k = np.asarray(a["keypoints"], float).reshape(17, 3)
        for j, p in enumerate(people):
            if a["num_keypoints"] > 0:
                pr = p.to_layout("coco17").xy
                cost[i, j] = 1.0 - oks(pr, k[:, :2], k[:, 2] > 0, a["area"])
            elif p.mask is not None:
                cost[i, j] = 1.0 - p.mask.iou(masks_gt[i])
    rows, cols = linear_sum_assignment(cost)
    return {int(r): int(c) for r, c in zip(rows, cols) if cost[r, c] < 0.9}


def selfie_image(seg: SelfieSegmenter, rgb: np.ndarray, roi_masks: list[PersonMask]) -> list[PersonMask]:
    h, w = rgb.shape[:2]
    roi = Roi(w / 2.0, h / 2.0, float(max(h, w)))
    full, (x0, y0) = roi_map_to_image(seg.on_roi(rgb, roi), roi, (h, w))
    img = np.zeros((h, w), np.float32)
    img[y0:y0 + full.shape[0], x0:x0 + full.shape[1]] = full
    own = np.stack([m.full() for m in roi_masks])
    arg = own.argmax(0)
    return [PersonMask.from_full(np.where((arg == i) & (own[i] > 0.05), img, 0.0), "selfie_image")
            for i in range(len(roi_masks))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--draw", type=Path, help="write mask overlays here (never commit them)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    folder = SHARED / "data" / "images" / "coco"
    if not (folder / "test_coco.json").is_file():
        print(f"skipped: {folder} not found (evaluation data lives in ../shared)")
        return 0
    d = json.loads((folder / "test_coco.json").read_text())
    dets = {src: BlazePoseDetector(num_threads=args.threads, masks=src) for src in ("roi", "roi+selfie")}
    seg = SelfieSegmenter(args.threads)
    ious = {"roi": [], "roi+selfie": [], "selfie-image": []}
    ms = {"roi": [], "roi+selfie": []}
    share = {"roi": [], "roi+selfie": []}
    labels = []
    for im in d["images"]:
        img = cv2.imread(str(folder / im["file_name"]))
        size = img.shape[:2]
        anns = [a for a in d["annotations"] if a["image_id"] == im["id"]]
        gts = [polygon_mask(a["segmentation"], size) for a in anns]
        people = {}
        for src, det in dets.items():
            people[src] = det.detect(img)
            t = det.last_timing
            ms[src].append(t["masks_ms"])
            share[src].append(t["total_ms"] / max(t["total_ms"] - t["masks_ms"], 1e-6))
        rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        people["selfie-image"] = [p.with_mask(m) for p, m in zip(
            people["roi"], selfie_image(seg, rgb, [p.mask for p in people["roi"]]))]
        m = match(people["roi"], anns, gts)
        for i, a in enumerate(anns):
            labels.append(f"{im['file_name'][-10:-4]}#{i}({int(a['area'])}px)")
            for src in ious:
                j = m.get(i)
                ious[src].append(0.0 if j is None else people[src][j].mask.iou(gts[i]))
        if args.draw is not None:
            _draw(img, people["roi"], gts, args.draw / f"masks_{Path(im['file_name']).stem}.png")
    print(f"person masks vs COCO polygons: {len(labels)} people / {len(d['images'])} images, "
          f"{args.threads} thread(s)")
    print("person: " + " ".join(labels))
    for src, v in ious.items():
        print(f"{src:13s} IoU median {np.median(v):.3f} mean {np.mean(v):.3f}  per person "
              f"{np.round(v, 2).tolist()}")
    for src in ("roi", "roi+selfie"):
        print(f"{src:13s} masks add {np.median(ms[src]):.1f} ms/image (median), the detector's time "
              f"x{np.median(share[src]):.2f}")
    return 0


def _draw(img, people, gts, path: Path) -> None:
    out = img.copy()
    gt = np.any(gts, axis=0) if gts else np.zeros(img.shape[:2], bool)
    colours = [(0, 140, 255), (255, 120, 0), (60, 200, 60), (200, 60, 200), (0, 220, 220)]
    for i, p in enumerate(people):
        m = p.mask.binary()
        out[m] = (0.5 * out[m] + 0.5 * np.array(colours[i % len(colours)])).astype(np.uint8)
    contours, _ = cv2.findContours(gt.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, (255, 255, 255), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), out)


if __name__ == "__main__":
    sys.exit(main())
