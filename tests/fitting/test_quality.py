"""Per-person quality flags (``assess_fit``): every warning branch, and none for a clean fit."""

import numpy as np

from smplify.fitting.quality import assess_fit
from smplify.keypoints import get_layout

NAMES = get_layout("coco17").joints


def _clean(**changes):
    """A person 400 px tall in a 800 x 1000 image, every keypoint used, 2 px off, 4 m away."""
    rng = np.random.default_rng(0)
    target = np.stack([rng.uniform(300, 500, 17), np.linspace(200, 600, 17)], 1)
    args = {"energy": 10.0, "fit_xy": target + 2.0 / np.sqrt(2), "target_xy": target,
            "used": np.ones(17, bool), "names": NAMES, "person_height_px": 400.0,
            "image_size": (800, 1000), "depth_m": 4.0}
    args.update(changes)
    return assess_fit(**args)


def test_a_clean_fit_warns_of_nothing():
    q = _clean()
    assert q.warnings == () and abs(q.reproj_median_px - 2.0) < 1e-6 and q.num_keypoints == 17


def test_each_warning_has_its_cause():
    few_torso = np.ones(17, bool)
    few_torso[[5, 6]] = False                                   # both shoulders unseen: 2 torso points
    assert _clean(used=few_torso).warnings == ("depth poorly constrained",)
    assert _clean(person_height_px=30.0).warnings[-2:] == ("depth poorly constrained",
                                                           "high reprojection error (6.7% of person height)")
    q = _clean(fit_xy=np.zeros((17, 2)) + 400.0)
    assert len(q.warnings) == 1 and q.warnings[0].startswith("high reprojection error")
    assert _clean(depth_m=0.1).warnings == ("depth implausible",)
    assert _clean(depth_m=float("nan")).warnings == ("depth implausible",)
    legs = np.ones(17, bool)
    legs[13:] = False
    assert _clean(used=legs).warnings == ("only upper body visible",)
    out = _clean(image_size=(450, 1000))
    assert out.warnings == ("partly outside the image",)
    assert _clean(extra_warnings=("facing direction ambiguous",)).warnings == ("facing direction ambiguous",)
