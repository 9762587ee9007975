"""SMPLify-X mode on real photos: the shared COCO-WholeBody annotations fitted through the CLI.

    python tests/benchmarks/bench_fit_wholebody.py [--reps 1] [--images 785,40083,...] [-- SMPLIFY_FLAGS ...]
    python tests/benchmarks/bench_fit_wholebody.py --picture samples/results/skier_hands_face.jpg

``--picture``: the skier (``000000000785.jpg``, CC BY 2.0, shippable with credit) cropped to its
person and enlarged 3x, fitted with ``--model anny-hands-face`` to its COCO-WholeBody points
(right hand and face annotated); the crop beside the overlay, head and right hand.

Needs ``../shared`` (evaluation-only photos: nothing is written outside a temporary folder).
Each photo is fitted by three whole ``smplify`` processes, as a user runs them, in turn:

- ``--model anny-hands-face --keypoints test_coco_wholebody.json`` (133 points: hands and face
  where annotated; the body's search on anny, then the hands and face stages);
- ``--model anny`` on the same file (the default fit: its hand points on anny's coarse hands,
  the face points unused);
- ``--model anny --keypoints test_coco.json`` (the same people's 17 body points: body-only).

Prints, over the annotated people with a valid hand / face:

- hands: the median distance of each hand's annotated points to the fit's, as a fraction of the
  long side of the annotation's hand box (issue 27: median <= 8 %); per model;
- face: the same for the 68 face points and the face box (issue 27: <= 5 %); anny has no face
  points (n/a);
- seconds per process of each and the median ratio of anny-hands-face to body-only per photo
  (run back to back, so the host's load swings mostly cancel), and the fits' own ``total``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "images" / "coco"
ANN = SHARED / "test_coco_wholebody.json"
#: name -> (model, keypoint file)
RUNS = {"anny-hands-face": ("anny-hands-face", ANN), "anny 133": ("anny", ANN),
        "anny coco17": ("anny", SHARED / "test_coco.json")}
MODELS = tuple(RUNS)
PARTS = (("lefthand", "left_hand"), ("righthand", "right_hand"), ("face", "face"))


def _fit(image: Path, run: str, out: Path, extra: list[str]) -> tuple[float, dict]:
    """One ``smplify`` process (``RUNS[run]``): wall seconds and its result.json."""
    model, ann = RUNS[run]
    cmd = [str(Path(sys.executable).parent / "smplify"), str(image), "--keypoints", str(ann), "--model", model,
           "--out", str(out), *extra]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env={**os.environ, "PYOPENGL_PLATFORM": "osmesa"})
    wall = time.perf_counter() - t0
    return wall, json.loads((out / image.stem / "result.json").read_text())


def _match(ann: dict, people: list[dict]) -> dict | None:
    """The fitted person whose input body points are the annotation's."""
    gt = np.array(ann["keypoints"], float).reshape(-1, 3)[:, :2]
    best, key = None, np.inf
    for p in people:
        if not p["ok"]:
            continue
        xy = np.array(p["keypoints2d_input"]["xy"], float)[:17]
        d = float(np.nanmedian(np.linalg.norm(xy - gt, axis=-1)))
        if d < key:
            best, key = p, d
    return best if key < 1.0 else None


def _part_errors(ann: dict, p: dict) -> dict[str, float]:
    """Part -> median point error / the part box's long side (annotated, valid parts only)."""
    out = {}
    hf = p.get("hands_face_keypoints2d") or {}
    names = p["keypoints2d_fit"]["joints"]
    fit = np.array(p["keypoints2d_fit"]["xy"], float)
    valid = np.array(p["keypoints2d_fit"]["valid"], bool)
    offsets = {"left_hand": 91, "right_hand": 112, "face": 23}  # wholebody133's order
    for key, part in PARTS:
        if not ann.get(f"{key}_valid"):
            continue
        gt = np.array(ann[f"{key}_kpts"], float).reshape(-1, 3)
        box = max(ann[f"{key}_box"][2:])
        o = offsets[part]
        idx = np.arange(o, o + len(gt))
        if part in hf:
            idx = np.array([names.index(j) for j in hf[part]["joints"]])
        use = (gt[:, 2] > 0) & valid[idx]
        if use.sum() == 0 or box <= 0:
            out[part] = float("nan")
            continue
        out[part] = float(np.median(np.linalg.norm(fit[idx][use] - gt[use, :2], axis=-1)) / box)
    return out


def run(args) -> None:
    anns = json.loads(ANN.read_text())
    by_image = {}
    for a in anns["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    ids = [int(i) for i in args.images.split(",")] if args.images else sorted(by_image)
    extra = list(args.flags)
    errs = {m: {"hand": [], "face": []} for m in MODELS}
    walls = {m: [] for m in MODELS}
    totals = {m: [] for m in MODELS}
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.reps):
            for k, iid in enumerate(ids):
                image = SHARED / f"{iid:012d}.jpg"
                order = MODELS if (k + r) % 2 == 0 else MODELS[::-1]  # alternate who goes first
                docs = {}
                for m in order:
                    wall, docs[m] = _fit(image, m, Path(tmp) / f"{m.replace(' ', '_')}_{r}", extra)
                    walls[m].append(wall)
                    totals[m].append(docs[m]["timings"]["total"])
                ratios.append(walls[MODELS[0]][-1] / walls[MODELS[2]][-1])
                if r:
                    continue
                for m in MODELS:
                    if docs[m]["layout"] != "wholebody133":  # body points only
                        continue
                    for a in by_image[iid]:
                        p = _match(a, docs[m]["people"])
                        if p is None:
                            continue
                        for part, e in _part_errors(a, p).items():
                            errs[m]["face" if part == "face" else "hand"].append(e)
                print(f"  {image.name}: " + ", ".join(f"{m} {walls[m][-1]:.1f} s" for m in MODELS), flush=True)
    print(f"{len(ids)} COCO-WholeBody photos, {args.reps} rep(s); flags {' '.join(extra) or 'default'}")
    for m in MODELS[:2]:
        h, f = np.array(errs[m]["hand"]), np.array(errs[m]["face"])
        hs = ", ".join(f"{100 * v:.1f}" for v in h)
        face = f"{100 * np.nanmedian(f):.1f} % (n={np.isfinite(f).sum()}: " + ", ".join(
            f"{100 * v:.1f}" for v in f) + ")" if np.isfinite(f).any() else "n/a"
        print(f"{m}: hand error / hand box, median {100 * np.nanmedian(h):.1f} % (n={np.isfinite(h).sum()}: {hs}); "
              f"face error / face box, median {face}")
    print("seconds per process, median: " + ", ".join(f"{m} {statistics.median(walls[m]):.2f}" for m in MODELS)
          + f"; {MODELS[0]} / {MODELS[2]} per photo, median x{statistics.median(ratios):.2f}; fit 'total', median: "
          + ", ".join(f"{m} {statistics.median(totals[m]):.2f}" for m in MODELS)
          + f" (x{statistics.median(totals[MODELS[0]]) / statistics.median(totals[MODELS[2]]):.2f})")


def picture(path: Path) -> None:
    """The close-up of ``--picture`` (see the module doc)."""
    import cv2

    a = next(x for x in json.loads(ANN.read_text())["annotations"] if x["image_id"] == 785)
    k = np.concatenate([np.array(a[f], float).reshape(-1, 3) for f in
                        ("keypoints", "foot_kpts", "face_kpts", "lefthand_kpts", "righthand_kpts")])
    x, y, w, h = a["bbox"]
    x0, y0, s = max(int(x - 20), 0), max(int(y - 20), 0), 3.0
    img = cv2.imread(str(SHARED / "000000000785.jpg"))
    crop = cv2.resize(img[y0:int(y + h + 20), x0:int(x + w + 20)], None, fx=s, fy=s, interpolation=cv2.INTER_CUBIC)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        cv2.imwrite(str(t / "skier_close.jpg"), crop)
        conf = (k[:, 2] > 0).astype(float)
        np.savetxt(t / "p.csv", np.c_[(k[:, :2] - [x0, y0]) * s * conf[:, None], conf], delimiter=",", fmt="%.2f")
        subprocess.run([str(Path(sys.executable).parent / "smplify"), str(t / "skier_close.jpg"), "--keypoints",
                        str(t / "p.csv"), "--layout", "wholebody133", "--model", "anny-hands-face", "--out", str(t / "o")],
                       check=True, capture_output=True, env={**os.environ, "PYOPENGL_PLATFORM": "osmesa"})
        over = cv2.imread(str(t / "o" / "skier_close" / "overlay.png"))
    both = cv2.hconcat([crop[30:600, 30:650], over[30:600, 30:650]])
    cv2.imwrite(str(path), cv2.resize(both, None, fx=0.6, fy=0.6, interpolation=cv2.INTER_AREA),
                [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"wrote {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=1, help="fit every photo this many times per model (timing)")
    ap.add_argument("--images", default="", help="comma-separated COCO image ids (default: all four)")
    ap.add_argument("--picture", type=Path, default=None, help="write the close-up JPEG here instead")
    ap.add_argument("flags", nargs="*", help="smplify fit flags for both models (after --)")
    args = ap.parse_args(argv)
    if not ANN.exists():
        print(f"skipped: {ANN} not found (needs ../shared)")
        return 0
    if args.picture:
        picture(args.picture)
        return 0
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
