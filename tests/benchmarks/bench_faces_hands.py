"""Face and hand keypoints of the bundled detector against the shared COCO-WholeBody annotations.

    python tests/benchmarks/bench_faces_hands.py [--threads N]

Needs ``../shared`` (evaluation-only photos; skips without it). Annotated people are matched to
detected ones by body-keypoint OKS. It prints, per setting:

- hands: of the valid GT hands (10 small ones, 11-29 px boxes, plus one of 31 px), how many get
  a hand (confidence > 0) and how many of those lie on it (median point error <= 0.2 x the
  hand box's long side); PCK@0.2 over all GT hand points; the median point error as a fraction
  of the box's long side over the hands found (the issue's "<= 8 % of the hand box");
- faces: of the valid GT faces (4, 21-29 px), how many get a face mesh, and the median
  distance from each of the 68 GT face points to the nearest of the 468 mesh points, as a
  fraction of the face box's long side (a proxy: the mesh and the 68 iBUG points are not the
  same points, so this measures where the mesh lies, not point correspondence);
- the median share of the detector's time that hands and face add (measured inside each detect
  call, so the host's load swings cancel), and its ms per image.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_detector import COCO_SIGMAS, SHARED, oks, to_eval_layout  # noqa: E402

from smplify.detectors.blazepose import BlazePoseDetector  # noqa: E402
from smplify.keypoints import get_layout  # noqa: E402


def _match(people, a):
    body = np.asarray(a["keypoints"], float).reshape(-1, 3)[:17]
    best, best_oks = None, 0.0
    for p in people:
        o = oks(to_eval_layout(p, get_layout("coco17").joints), body[:, :2], body[:, 2] > 0, a["area"],
                COCO_SIGMAS)
        if o > best_oks:
            best, best_oks = p, o
    return best


def evaluate(det: BlazePoseDetector, folder: Path) -> dict:
    d = json.loads((folder / "test_coco_wholebody.json").read_text())
    r = {"hands": 0, "hands_found": 0, "hands_on": 0, "hand_pts": 0, "hand_hits": 0, "hand_err": [],
         "faces": 0, "faces_found": 0, "face_err": [], "ms": [], "share": []}
    for im in d["images"]:
        anns = [a for a in d["annotations"] if a["image_id"] == im["id"]]
        people = det.detect(cv2.imread(str(folder / im["file_name"])))
        t = det.last_timing
        r["ms"].append(t["total_ms"])
        r["share"].append(t["total_ms"] / max(t["total_ms"] - t["hands_ms"] - t["face_ms"], 1e-6))
        lay = get_layout(det.layout)
        for a in anns:
            p = _match(people, a)
            for side in ("left", "right"):
                if not a.get(f"{side}hand_valid"):
                    continue
                gt = np.asarray(a[f"{side}hand_kpts"], float).reshape(21, 3)
                size = max(a[f"{side}hand_box"][2:])
                vis = gt[:, 2] > 0
                r["hands"] += 1
                r["hand_pts"] += int(vis.sum())
                if p is None or not det.hands:
                    continue
                i0 = lay.index(f"{side}_hand_root")
                pr, conf = p.xy[i0:i0 + 21], p.conf[i0:i0 + 21]
                if conf.max() <= 0:
                    continue
                err = np.linalg.norm(pr - gt[:, :2], axis=1)[vis] / size
                r["hands_found"] += 1
                r["hands_on"] += int(np.median(err) <= 0.2)
                r["hand_hits"] += int((err <= 0.2).sum())
                r["hand_err"].append(float(np.median(err)))
            if a.get("face_valid"):
                r["faces"] += 1
                if p is None or not det.face or p.conf[-1] <= 0:
                    continue
                gt = np.asarray(a["face_kpts"], float).reshape(68, 3)
                mesh = p.xy[-468:]
                dist = np.linalg.norm(gt[:, None, :2] - mesh[None], axis=2).min(1)[gt[:, 2] > 0]
                r["faces_found"] += 1
                r["face_err"].append(float(np.median(dist) / max(a["face_box"][2:])))
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    folder = SHARED / "data" / "images" / "coco"
    if not (folder / "test_coco_wholebody.json").is_file():
        print(f"skipped: {folder} not found (evaluation data lives in ../shared)")
        return 0
    settings = {
        "body only": dict(),
        "hands, wrist crop only": dict(hands=True, hand_search="wrist"),
        "hands, + palm detector (default)": dict(hands=True),
        "hands, + forearm crops + palm detector": dict(hands=True, hand_search="all"),
        "face": dict(face=True),
        "hands + face (defaults)": dict(hands=True, face=True),
    }
    print(f"COCO-WholeBody photos, {args.threads} thread(s)")
    for name, kw in settings.items():
        det = BlazePoseDetector(num_threads=args.threads, **kw)
        det.detect(cv2.imread(str(folder / "000000000785.jpg")))  # warm-up
        r = evaluate(det, folder)
        line = f"{name:40s} x{np.median(r['share']):.2f} of body only, {np.median(r['ms']):6.0f} ms/img"
        if det.hands:
            he = np.median(r["hand_err"]) if r["hand_err"] else float("nan")
            line += (f" | hands {r['hands_found']}/{r['hands']} found, {r['hands_on']} on the hand, "
                     f"PCK@0.2 {r['hand_hits'] / max(r['hand_pts'], 1):.3f}, median err {100 * he:.1f} % of box")
        if det.face:
            fe = np.median(r["face_err"]) if r["face_err"] else float("nan")
            line += f" | faces {r['faces_found']}/{r['faces']} found, nearest-mesh err {100 * fe:.1f} % of box"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
