import numpy as np
import pytest

from smplify.errors import LayoutError, ShapeError
from smplify.keypoints import Keypoints2D, convert_layout, get_layout, layout_names


def test_sizes():
    sizes = {"coco17": 17, "coco17_feet": 23, "body25": 25, "body25_hands": 67,
             "body25_hands_face": 137, "blazepose33": 33, "wholebody133": 133,
             "h36m17": 17, "mpii16": 16, "openpose_coco18": 18}
    for name, k in sizes.items():
        assert len(get_layout(name)) == k, name


def test_alias_and_unknown():
    assert get_layout("COCO").name == "coco17"
    with pytest.raises(LayoutError, match="unknown keypoint layout 'bogus'"):
        get_layout("bogus")


def test_wholebody_prefix_is_coco():
    wb = get_layout("wholebody133").joints
    assert wb[:17] == get_layout("coco17").joints
    assert wb[17:23] == get_layout("coco17_feet").joints[17:]
    assert wb[91] == "left_hand_root" and wb[112] == "right_hand_root"


def test_flip_permutation_swaps_sides():
    lay = get_layout("coco17")
    p = lay.flip_permutation()
    assert lay.joints[p[lay.index("left_wrist")]] == "right_wrist"
    assert p[lay.index("nose")] == lay.index("nose")


def test_convert_by_name_and_derived():
    coco = get_layout("coco17")
    xy = np.arange(34, dtype=np.float32).reshape(17, 2)
    conf = np.linspace(0.1, 1.0, 17).astype(np.float32)
    out, c = convert_layout(xy, conf, "coco17", "body25")
    b = get_layout("body25")
    for name in coco.joints:
        np.testing.assert_allclose(out[b.index(name)], xy[coco.index(name)])
    neck = b.index("neck")
    np.testing.assert_allclose(out[neck], 0.5 * (xy[5] + xy[6]))
    assert c[neck] == pytest.approx(min(conf[5], conf[6]))
    assert c[b.index("left_heel")] == 0  # coco17 has no heel


def test_convert_batched_3d():
    xyz = np.random.rand(4, 17, 3).astype(np.float32)
    out, c = convert_layout(xyz, np.ones((4, 17), np.float32), "coco17", "h36m17")
    assert out.shape == (4, 17, 3) and c.shape == (4, 17)
    h = get_layout("h36m17")
    np.testing.assert_allclose(out[:, h.index("pelvis")], 0.5 * (xyz[:, 11] + xyz[:, 12]), rtol=1e-6)


def test_keypoints2d_cleans_nan_and_checks_shape():
    xy = np.zeros((17, 2), np.float32)
    xy[3] = np.nan
    conf = np.full(17, 0.9, np.float32)
    conf[4] = 7.0
    kp = Keypoints2D("coco17", xy, conf)
    assert kp.conf[3] == 0 and np.isfinite(kp.xy).all() and kp.conf[4] == 1.0
    with pytest.raises(ShapeError, match=r"expected \(17, 2\)"):
        Keypoints2D("coco17", np.zeros((16, 2)), np.zeros(16))


def test_keypoints2d_bbox_and_to_layout():
    xy = np.random.rand(17, 2).astype(np.float32) * 100
    conf = np.ones(17, np.float32)
    conf[0] = 0
    kp = Keypoints2D("coco17", xy, conf, track_id=3)
    np.testing.assert_allclose(kp.bbox[:2], xy[1:].min(0))
    kp25 = kp.to_layout("body25")
    assert kp25.layout == "body25" and kp25.track_id == 3 and kp25.num_visible == 16 + 2 - 0
    assert set(layout_names()) >= {"coco17", "body25", "h36m17"}


def test_flip_permutation_swaps_suffixed_sides_too():
    lay = get_layout("blazepose33")
    p = lay.flip_permutation()
    j = list(lay.joints)
    assert j[p[j.index("mouth_left")]] == "mouth_right" and j[p[j.index("left_heel")]] == "right_heel"
    assert j[p[j.index("nose")]] == "nose" and sorted(p) == list(range(len(j)))
