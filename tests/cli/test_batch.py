"""A folder of photos fitted as batches: the same people, as good fits as image by image, and the
same numbers from run to run.

Batched and image-by-image fits are not equal to rounding: float32 sums depend on a problem's row
in the batch, and L-BFGS's line searches carry those last bits into visible differences (two copies
of the skier in one batch end 0.03 rad apart; over 30 photos the fitted 2D keypoints differ by a
median 2 px, at equal quality). So this test checks quality and reproducibility, not equality.
"""

from __future__ import annotations

import json

import cv2
import numpy as np

from smplify.cli.main import main

FAST = ["--hypotheses", "2", "--retrieved", "0", "--max-iters", "6", "--pose-prior", "l2", "--no-capsules",
        "--no-render", "--mesh-format", "none", "--no-npz"]
BASE = np.array([[320, 80], [330, 70], [310, 70], [340, 75], [300, 75], [360, 120], [280, 120], [380, 180],
                 [260, 180], [390, 240], [250, 240], [345, 250], [295, 250], [350, 330], [290, 330],
                 [355, 410], [285, 410]], float)


def _openpose(people: list[np.ndarray]) -> dict:
    from smplify.keypoints import Keypoints2D

    rows = []
    for xy in people:
        k = Keypoints2D("coco17", xy, np.ones(17)).to_layout("body25")
        rows.append({"pose_keypoints_2d": np.c_[k.xy, k.conf].ravel().tolist()})
    return {"version": 1.3, "people": rows}


def test_batched_fits_equal_one_by_one(tmp_path):
    kp = tmp_path / "kp"
    kp.mkdir()
    photos = tmp_path / "photos"
    photos.mkdir()
    scenes = {"a": [BASE], "b": [BASE * 0.8 + [40, 60]], "c": [BASE * 0.6 + [-120, 100], BASE * 0.6 + [200, 110]]}
    for stem, people in scenes.items():
        cv2.imwrite(str(photos / f"{stem}.jpg"), np.full((480, 640, 3), 128, np.uint8))
        (kp / f"{stem}_keypoints.json").write_text(json.dumps(_openpose(people)))
    docs = {}
    for run, batch in (("one", "1"), ("batched", "3"), ("again", "3")):
        out = tmp_path / run
        assert main([str(photos), "--keypoints", str(kp), "--out", str(out), "--batch", batch, *FAST]) == 0
        docs[run] = {s: json.loads((out / s / "result.json").read_text()) for s in scenes}
    assert docs["batched"]["a"]["timings"]["images_in_batch"] == 3.0
    assert docs["one"]["a"]["timings"]["images_in_batch"] == 1.0
    for stem in scenes:
        one, batched, again = (docs[r][stem]["people"] for r in ("one", "batched", "again"))
        assert len(one) == len(batched) == len(scenes[stem]) and all(p["ok"] for p in one + batched)
        for p, q, r in zip(one, batched, again):
            assert q["pose"] == r["pose"] and q["transl"] == r["transl"]  # the same batch, the same numbers
            assert q["keypoints2d_input"]["xy"] == p["keypoints2d_input"]["xy"]  # the same person, same order
            e1, e2 = p["quality"]["reproj_median_px"], q["quality"]["reproj_median_px"]
            assert e2 < 1.5 * e1 + 1.0 and e1 < 1.5 * e2 + 1.0, (stem, e1, e2)


def test_two_fitting_workers_give_one_workers_fits(tmp_path, monkeypatch):
    """Batches fitted two at a time come out in input order with the numbers of one worker."""
    from smplify.fitting.config import FitConfig
    from smplify.photos import batch

    assert batch.fit_workers(FitConfig(), 16) == (2 if (__import__("os").cpu_count() or 1) >= 2 else 1)
    assert batch.fit_workers(FitConfig(), 1) == 1 and batch.fit_workers(FitConfig(threads=2), 16) == 1
    kp, photos = tmp_path / "kp", tmp_path / "photos"
    kp.mkdir()
    photos.mkdir()
    scenes = {f"p{i}": [BASE * (0.6 + 0.1 * i) + [20 * i, 10 * i]] for i in range(4)}
    for stem, people in scenes.items():
        cv2.imwrite(str(photos / f"{stem}.jpg"), np.full((480, 640, 3), 128, np.uint8))
        (kp / f"{stem}_keypoints.json").write_text(json.dumps(_openpose(people)))
    docs = {}
    for run, workers in (("two", 2), ("one", 1)):
        monkeypatch.setattr(batch, "fit_workers", lambda cfg, n, w=workers: w)
        out = tmp_path / run
        assert main([str(photos), "--keypoints", str(kp), "--out", str(out), "--batch", "1", *FAST]) == 0
        docs[run] = {s: json.loads((out / s / "result.json").read_text()) for s in scenes}
    for stem in scenes:
        two, one = docs["two"][stem]["people"], docs["one"][stem]["people"]
        assert [p["pose"] for p in two] == [p["pose"] for p in one] and [p["transl"] for p in two] == [p["transl"] for p in one]
        assert two[0]["keypoints2d_input"]["xy"] == one[0]["keypoints2d_input"]["xy"]  # each image its own people
