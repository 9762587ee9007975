"""Benchmark of the bundled BlazePose detector against COCO / MPII ground truth.

    python tests/benchmarks/bench_detector.py [--draw DIR] [--threads N] [--settings "tta none,default"] [--no-extras]

Needs ``../shared`` (evaluation-only images; skips with a message without it). Prints, per
setting (multi-person with/without the second landmark pass, single person):

- PCK@0.1: a joint is correct when within 0.1 x the GT person's box diagonal. COCO: the 17 COCO
  joints (BlazePose-33 -> COCO-17 by joint name); "visible" = COCO v=2, on people whose GT box is
  taller than 200 px (the acceptance target, >= 0.85), and also on every labelled joint of every
  person. MPII: the 12 limb joints (shoulders, elbows, wrists, hips, knees, ankles), GT box = the
  box of the labelled joints.
- mean OKS (COCO's sigmas; area = the annotation's ``area``, MPII: the joints' box area) over GT
  people; a missed person counts 0.
- Human3.6M (the 4 shared frames): the first person's 12 limb joints' 2D error against the
  given 2D, mean / max px per frame (``tta`` settings: how many landmark passes per person).
- ms per image (after a warm-up; the detector's own wall time on this CPU with ``--threads``,
  and its CPU time, which the other jobs on a shared machine disturb less).

- false people: detections that are no annotated person's (:func:`false_people`; in brackets
  those on unannotated people: COCO crowds and small people, MPII's :data:`MPII_UNANNOTATED`),
  and on Human3.6M the people beyond the one each frame shows.

Detections are matched to GT people by Hungarian assignment on 1 - OKS. It also checks that two
people are found in pose2sim ``multi_person_cam01.mp4`` frame 0 and sports2d ``two_people.mp4``
frame 60. ``--draw DIR`` writes the skeletons as PNGs (never commit drawings of evaluation images).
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
from smplify.keypoints import get_layout

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
COCO_SIGMAS = np.array([.26, .25, .25, .35, .35, .79, .79, .72, .72, .62, .62, 1.07, 1.07, .87, .87,
                        .89, .89]) / 10.0
MPII_LIMBS = ("right_ankle", "right_knee", "right_hip", "left_hip", "left_knee", "left_ankle",
              "right_wrist", "right_elbow", "right_shoulder", "left_shoulder", "left_elbow", "left_wrist")


def oks(pred: np.ndarray, gt: np.ndarray, vis: np.ndarray, area: float, sigmas: np.ndarray) -> float:
    """COCO object keypoint similarity of ``(K, 2)`` predictions vs GT over the ``vis`` joints."""
    if not vis.any():
        return 0.0
    d2 = ((pred - gt) ** 2).sum(1)
    e = d2 / (2.0 * max(area, 1.0) * (2 * sigmas) ** 2)
    return float(np.exp(-e)[vis].mean())


def load_coco(folder: Path):
    d = json.loads((folder / "test_coco.json").read_text())
    by_img = {im["id"]: (im["file_name"], []) for im in d["images"]}
    for a in d["annotations"]:
        if a.get("num_keypoints", 0) == 0 or a.get("iscrowd", 0):
            continue
        k = np.asarray(a["keypoints"], float).reshape(17, 3)
        x, y, w, h = a["bbox"]
        by_img[a["image_id"]][1].append({"xy": k[:, :2], "v": k[:, 2], "area": a["area"],
                                         "box_h": h, "diag": float(np.hypot(w, h)),
                                         "box": np.array([x, y, x + w, y + h])})
    return [(folder / f, people) for f, people in by_img.values()]


def load_mpii(folder: Path):
    d = json.loads((folder / "test_mpii.json").read_text())
    lay = get_layout("mpii16")
    idx = [lay.index(j) for j in MPII_LIMBS]
    by_img: dict[str, list] = {}
    for a in d:
        j = np.asarray(a["joints"], float)
        v = np.asarray(a["joints_vis"], float) * (j[:, 0] > 0)
        lab = v > 0
        p = j[lab]
        w, h = np.ptp(p[:, 0]), np.ptp(p[:, 1])
        by_img.setdefault(a["image"], []).append({
            "xy": j[idx], "v": 2 * v[idx], "area": float(w * h), "box_h": float(h),
            "diag": float(np.hypot(w, h)), "box": np.r_[p.min(0), p.max(0)]})
    return [(folder / f, people) for f, people in by_img.items()]


#: people in the shared MPII photos that the MPII file does not annotate (it labels one person
#: per photo), boxes (x0, y0, x1, y1 px) read off the images: a detection on them is not false
MPII_UNANNOTATED = {"005808361.jpg": [(330, 140, 630, 850), (-200, 530, 80, 700)],
                    "052475643.jpg": [(460, 120, 600, 440)]}


def unlabelled_regions(folder: Path) -> dict[str, list[np.ndarray]]:
    """Per photo, the boxes of people no keypoints annotate: COCO's crowd regions and its
    people without keypoints (too small), MPII's :data:`MPII_UNANNOTATED`."""
    out: dict[str, list[np.ndarray]] = {}
    if (folder / "test_coco.json").is_file():
        d = json.loads((folder / "test_coco.json").read_text())
        files = {im["id"]: im["file_name"] for im in d["images"]}
        for a in d["annotations"]:
            if a.get("num_keypoints", 0) == 0 or a.get("iscrowd", 0):
                x, y, w, h = a["bbox"]
                out.setdefault(files[a["image_id"]], []).append(np.array([x, y, x + w, y + h]))
    for name, boxes in MPII_UNANNOTATED.items():
        out.setdefault(name, []).extend(np.array(b, float) for b in boxes)
    return out


def _box_iou(a: np.ndarray, b: np.ndarray) -> float:
    inter = max(min(a[2], b[2]) - max(a[0], b[0]), 0) * max(min(a[3], b[3]) - max(a[1], b[1]), 0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / max(union, 1e-6))


def false_people(preds, boxes, gts, sigmas, unlabelled) -> tuple[int, int]:
    """``(false, unlabelled)`` detections in one photo.

    A detection is a GT person's (one each, Hungarian on 1 - OKS) when their OKS > 0.1 or
    their box IoU > 0.3; one that is nobody's but lies half inside an ``unlabelled`` box
    (crowd, unannotated person) counts as unlabelled, the rest as false (a second detection of
    one GT person is false too). ``preds``: eval-layout points per detection; ``boxes``: their
    (x0, y0, x1, y1) boxes over all 33 points.
    """
    cost = np.ones((len(gts), max(len(preds), 1)))
    for i, g in enumerate(gts):
        for j, (pr, b) in enumerate(zip(preds, boxes)):
            o = oks(pr, g["xy"], g["v"] > 0, g["area"], sigmas)
            if o > 0.1 or _box_iou(b, g["box"]) > 0.3:
                cost[i, j] = 1.0 - o
    rows, cols = linear_sum_assignment(cost) if preds else (np.zeros(0, int), np.zeros(0, int))
    matched = {c for r, c in zip(rows, cols) if cost[r, c] < 1.0}
    false = unl = 0
    for j, b in enumerate(boxes):
        if j in matched:
            continue
        area = max((b[2] - b[0]) * (b[3] - b[1]), 1e-6)
        inside = any(max(min(b[2], u[2]) - max(b[0], u[0]), 0) * max(min(b[3], u[3]) - max(b[1], u[1]), 0)
                     > 0.5 * area for u in unlabelled)
        unl, false = unl + inside, false + (not inside)
    return false, unl


def to_eval_layout(kp, names):
    lay = get_layout(kp.layout)
    xy = np.stack([kp.xy[lay.index(n)] for n in names])
    return xy


def evaluate(det: BlazePoseDetector, items, names, sigmas, draw: Path | None, tag: str, unlabelled=None):
    """PCK / OKS / ms per image (see the module doc), and ``[false, unlabelled]`` detections
    (:func:`false_people`) over the photos."""
    hits = {"vis200": [0, 0], "all": [0, 0]}
    nfalse = [0, 0]
    oks_all, times = [], []
    for path, gts in items:
        img = cv2.imread(str(path))
        det.detect(img)  # warm-up (first call per size)
        t, c = time.perf_counter(), time.process_time()
        people = det.detect(img)
        times.append((1e3 * (time.perf_counter() - t), 1e3 * (time.process_time() - c)))
        preds = [to_eval_layout(p, names) for p in people]
        f, u = false_people(preds, [p.bbox for p in people], gts, sigmas, (unlabelled or {}).get(path.name, []))
        nfalse[0] += f; nfalse[1] += u
        cost = np.ones((len(gts), max(len(preds), 1)))
        for i, g in enumerate(gts):
            for j, pr in enumerate(preds):
                cost[i, j] = 1.0 - oks(pr, g["xy"], g["v"] > 0, g["area"], sigmas)
        rows, cols = linear_sum_assignment(cost) if preds else (np.zeros(0, int), np.zeros(0, int))
        match = {r: c for r, c in zip(rows, cols) if cost[r, c] < 1.0}
        for i, g in enumerate(gts):
            pr = preds[match[i]] if i in match else None
            oks_all.append(0.0 if pr is None else 1.0 - cost[i, match[i]])
            ok = (np.zeros(len(names), bool) if pr is None
                  else np.linalg.norm(pr - g["xy"], axis=1) <= 0.1 * g["diag"])
            lab, vis = g["v"] > 0, g["v"] == 2
            hits["all"][0] += int(ok[lab].sum()); hits["all"][1] += int(lab.sum())
            if g["box_h"] > 200:
                hits["vis200"][0] += int(ok[vis].sum()); hits["vis200"][1] += int(vis.sum())
        if draw is not None:
            _draw(img, people, gts, names, draw / f"{tag}_{path.stem}.png")
    pck = {k: (h / n if n else float("nan"), n) for k, (h, n) in hits.items()}
    return pck, float(np.mean(oks_all)), np.mean(times, axis=0), len(oks_all), nfalse


def _draw(img, people, gts, names, out: Path):
    vis = img.copy()
    for g in gts:
        for (x, y), v in zip(g["xy"], g["v"]):
            if v > 0:
                cv2.drawMarker(vis, (int(x), int(y)), (255, 255, 255), cv2.MARKER_CROSS, 8, 2)
    for p in people:
        lay = get_layout(p.layout)
        for a, b in lay.edge_indices():
            side = lay.joints[a]
            col = (0, 0, 255) if side.startswith("left") else (255, 0, 0) if side.startswith("right") else (0, 255, 0)
            cv2.line(vis, tuple(int(v) for v in p.xy[a]), tuple(int(v) for v in p.xy[b]), col, 2)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), vis)


def evaluate_hands(det: BlazePoseDetector, folder: Path):
    """Hand points vs COCO-WholeBody GT: PCK at 0.2 x the GT hand box's long side, and the
    fraction of GT hands whose detection has confidence > 0."""
    d = json.loads((folder / "test_coco_wholebody.json").read_text())
    files = {im["id"]: im["file_name"] for im in d["images"]}
    lay = get_layout("blazepose33_hands")
    hits = total = hands = found = 0
    for image_id, name in files.items():
        anns = [a for a in d["annotations"] if a["image_id"] == image_id and
                (a.get("lefthand_valid") or a.get("righthand_valid"))]
        if not anns:
            continue
        people = det.detect(cv2.imread(str(folder / name)))
        for a in anns:
            body = np.asarray(a["keypoints"], float).reshape(-1, 3)[:17]
            best, best_oks = None, 0.0
            for p in people:
                pr = to_eval_layout(p, get_layout("coco17").joints)
                o = oks(pr, body[:, :2], body[:, 2] > 0, a["area"], COCO_SIGMAS)
                if o > best_oks:
                    best, best_oks = p, o
            for side in ("left", "right"):
                if not a.get(f"{side}hand_valid"):
                    continue
                gt = np.asarray(a[f"{side}hand_kpts"], float).reshape(21, 3)
                box = a[f"{side}hand_box"]
                vis = gt[:, 2] > 0
                hands += 1
                total += int(vis.sum())
                if best is None:
                    continue
                i0 = lay.index(f"{side}_hand_root")
                pr, conf = best.xy[i0:i0 + 21], best.conf[i0:i0 + 21]
                found += int(conf.max() > 0)
                ok = np.linalg.norm(pr - gt[:, :2], axis=1) <= 0.2 * max(box[2], box[3], 1.0)
                hits += int((ok & vis & (conf > 0)).sum())
    return hits / max(total, 1), found, hands


def compare_to_mediapipe(ref_path: Path, threads: int) -> None:
    """Mean pixel distance of our single-person, one-pass pipeline to mediapipe's own Pose."""
    ref = np.load(ref_path)
    det = BlazePoseDetector(num_threads=threads, max_people=1, min_score=0.5)
    folders = [Path(__file__).resolve().parents[2] / "samples"] + [
        SHARED / "data" / "images" / k for k in ("coco", "mpii")]
    rows = []
    for name in ref.files:
        path = next((f / name for f in folders if (f / name).is_file()), None)
        if path is None:
            continue
        people = det.detect(cv2.imread(str(path)))
        r = ref[name]
        d = [float(np.linalg.norm(p.xy - r[:, :2], axis=1).mean()) for p in people]
        rows.append(min(d) if d else float("nan"))
    print(f"vs mediapipe 0.10.21 Pose (static, full): mean landmark distance per image "
          f"{np.round(rows, 2).tolist()} px, mean {np.nanmean(rows):.2f} px")


def video_frame(path: Path, index: int):
    cap = cv2.VideoCapture(str(path))
    cap.set(cv2.CAP_PROP_POS_FRAMES, index)
    ok, frame = cap.read()
    cap.release()
    return frame if ok else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--draw", type=Path, help="write skeleton PNGs here (never commit them)")
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime threads (default 1)")
    ap.add_argument("--mediapipe-ref", type=Path,
                    help="npz from tests/benchmarks/mediapipe_reference.py: compare to mediapipe")
    ap.add_argument("--video-setting", default="multi, tiling 2 (default)",
                    help="setting for the video checks")
    ap.add_argument("--settings", default=None, help="comma-separated parts of setting names to run (default: all)")
    ap.add_argument("--no-extras", action="store_true", help="skip the hands, mediapipe and video checks")
    args = ap.parse_args(argv)
    data = SHARED / "data"
    if not (data / "images" / "coco" / "test_coco.json").is_file():
        print(f"skipped: {data} not found (evaluation data lives in ../shared)")
        return 0
    coco = load_coco(data / "images" / "coco")
    mpii = load_mpii(data / "images" / "mpii")
    coco_names = get_layout("coco17").joints
    settings = {
        "single (max_people=1)": dict(max_people=1),
        "multi, tiling 0": dict(tiling=0),
        "multi, tiling 1": dict(tiling=1),
        "multi, tiling 2, tta none": dict(tta="none"),
        "multi, tiling 2 (default)": dict(),
        "multi, tiling 2, no refute": dict(refute=False),
        "multi, tiling 2, tta flip": dict(tta="flip"),
        "multi, tiling 2, flip+second": dict(tta="flip+second"),
        "multi, tiling 2, refine": dict(refine=True),
        "multi, tiling 2, score 0.5": dict(min_score=0.5),
    }
    if args.settings:
        settings = {k: v for k, v in settings.items() if any(w in k for w in args.settings.split(","))}
    print(f"BlazePose (full) on onnxruntime, {args.threads} thread(s); "
          f"COCO: {sum(len(p) for _, p in coco)} people / {len(coco)} images, "
          f"MPII: {sum(len(p) for _, p in mpii)} people / {len(mpii)} images")
    print(f"{'setting':28s} {'set':5s} {'PCK@0.1 vis>200px':>18s} {'PCK@0.1 all':>12s} {'OKS':>6s} {'ms/img':>7s} {'cpu ms':>7s}"
          f" {'false (unlab.)':>14s}")
    unl = {**unlabelled_regions(data / "images" / "coco"), **unlabelled_regions(data / "images" / "mpii")}
    for name, kw in settings.items():
        det = BlazePoseDetector(num_threads=args.threads, **kw)
        for set_name, items, names, sig in (("coco", coco, coco_names, COCO_SIGMAS),
                                            ("mpii", mpii, MPII_LIMBS, _mpii_sigmas())):
            tag = name.replace(",", "").replace(" ", "_") + "_" + set_name
            pck, mo, ms, n, nf = evaluate(det, items, names, sig, args.draw, tag, unl)
            v, a = pck["vis200"], pck["all"]
            print(f"{name:28s} {set_name:5s} {v[0]:11.3f} ({v[1]:3d}) {a[0]:6.3f} ({a[1]:3d}) {mo:6.3f} {ms[0]:7.1f} {ms[1]:7.1f}"
                  f" {nf[0]:7d} ({nf[1]:d})")
        counts: list[int] = []
        h36m = h36m_errors(det, data / "h36m", counts)
        if h36m:
            print(f"{name:28s} h36m  limb joints' 2D error, mean / max px per frame: "
                  + ", ".join(f"{m:.1f} / {x:.1f}" for m, x in h36m)
                  + f"; people per frame {counts} (1 each: {sum(max(c - 1, 0) for c in counts)} false)")
    if args.no_extras:
        return 0
    if args.mediapipe_ref is not None:
        compare_to_mediapipe(args.mediapipe_ref, args.threads)
    hdet = BlazePoseDetector(num_threads=args.threads, hands=True)
    pck_h, found, n_hands = evaluate_hands(hdet, data / "images" / "coco")
    print(f"hands (COCO-WholeBody, {n_hands} valid GT hands, 11-29 px boxes): found {found}, "
          f"PCK@0.2 of the hand box {pck_h:.3f}")
    det = BlazePoseDetector(num_threads=args.threads, **settings[args.video_setting])
    print(f"videos with setting {args.video_setting!r}:")
    for rel, idx in (("video/pose2sim/multi_person_cam01.mp4", 0), ("video/sports2d/two_people.mp4", 60)):
        frame = video_frame(data / rel, idx)
        if frame is None:
            print(f"{rel} frame {idx}: cannot read")
            continue
        people = det.detect(frame)
        print(f"{rel} frame {idx}: {len(people)} people found (expected >= 2), "
              f"scores {[round(p.score, 3) for p in people]}, {det.last_timing['total_ms']:.0f} ms")
        if args.draw is not None:
            _draw(frame, people, [], (), args.draw / f"video_{Path(rel).stem}_{idx}.png")
    return 0


#: Human3.6M's 12 limb joints (``test_h36m_body3d.npz`` ``part`` rows) by BlazePose name
H36M_LIMBS = {1: "right_hip", 2: "right_knee", 3: "right_ankle", 4: "left_hip", 5: "left_knee", 6: "left_ankle",
              11: "left_shoulder", 12: "left_elbow", 13: "left_wrist", 14: "right_shoulder", 15: "right_elbow",
              16: "right_wrist"}


def h36m_errors(det: BlazePoseDetector, folder: Path, counts: list | None = None) -> list[tuple[float, float]]:
    """Per shared Human3.6M frame, the first person's limb joints' 2D error against the given 2D
    (image px, lens distortion kept on both): ``(mean, max)``; ``[]`` without the frames. The
    H36M hips are joint centres, BlazePose's are not: a few px of the error are that.
    ``counts`` (a list) gets the number of people found per frame (each shows one person)."""
    f = folder / "test_h36m_body3d.npz"
    if not f.is_file():
        return []
    d = np.load(f)
    out = []
    for name, part in zip(d["imgname"], d["part"]):
        people = det.detect(cv2.imread(str(folder / name)))
        if counts is not None:
            counts.append(len(people))
        if not people:
            out.append((float("nan"), float("nan")))
            continue
        xy = to_eval_layout(people[0], list(H36M_LIMBS.values()))
        e = np.linalg.norm(xy - part[list(H36M_LIMBS), :2], axis=1)
        out.append((float(e.mean()), float(e.max())))
    return out


def _mpii_sigmas() -> np.ndarray:
    coco = get_layout("coco17").joints
    return np.array([COCO_SIGMAS[coco.index(n)] for n in MPII_LIMBS])


if __name__ == "__main__":
    sys.exit(main())
