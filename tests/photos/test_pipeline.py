"""The photo pipeline's reading side: images prepared two at a time come out in input order, each
with its own people, and one unreadable image is reported without stopping the others."""

from __future__ import annotations

import threading
import time

import numpy as np

from smplify.keypoints import Keypoints2D
from smplify.photos.batch import _prepared


def test_prepared_in_input_order_while_two_run_at_once(tmp_path):
    images = [np.full((40 + i, 60, 3), i, np.uint8) for i in range(7)]
    bad = tmp_path / "missing.jpg"
    running, most = [0], [0]
    lock = threading.Lock()

    def make_source():
        def source(image, path):
            with lock:
                running[0] += 1
                most[0] = max(most[0], running[0])
            time.sleep(0.05 if image[0, 0, 0] % 2 == 0 else 0.01)  # even images finish after odd ones
            with lock:
                running[0] -= 1
            return [Keypoints2D("coco17", np.full((17, 2), float(image[0, 0, 0])), np.ones(17))]
        return source

    out = list(_prepared([*images[:3], bad, *images[3:]], make_source, {}, None))
    assert len(out) == 8 and most[0] == 2
    assert out[3].fit.error is not None and str(bad) in str(out[3].fit.error)
    good = [r for i, r in enumerate(out) if i != 3]
    assert [r.fit.image.shape[0] for r in good] == [40 + i for i in range(7)]
    assert [float(r.people[0].xy[0, 0]) for r in good] == [float(i) for i in range(7)]
