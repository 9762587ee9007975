"""Person masks: the type, the ROI -> image warp, overlap resolution, and users' mask files."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from smplify.detectors.blazepose_roi import Roi, crop
from smplify.detectors.person_masks import assign_pixels, roi_map_to_image
from smplify.detectors.user_masks import read_user_masks
from smplify.errors import ShapeError
from smplify.keypoints import Keypoints2D, PersonMask


def test_person_mask_box_and_full():
    full = np.zeros((40, 60), np.float32)
    full[10:20, 30:45] = 0.8
    m = PersonMask.from_full(full, "test", pad=0)
    assert m.box == (30, 10, 45, 20) and m.prob.shape == (10, 15)
    np.testing.assert_array_equal(m.full(), full)
    assert m.area() == 150 and m.iou(full > 0.5) == 1.0
    assert PersonMask.from_full(np.zeros((5, 5))).area() == 0
    with pytest.raises(ShapeError):
        PersonMask(np.ones((10, 10)), (55, 0), (40, 60))


def test_roi_map_warps_back_onto_the_crop_it_came_from():
    """A crop's own pixels, warped back, land where they were taken from (rotated ROI)."""
    h, w = 120, 160
    img = np.zeros((h, w), np.float32)
    img[40:80, 50:90] = 1.0
    roi = Roi(70.0, 60.0, 90.0, 0.5)
    back, (x0, y0) = roi_map_to_image(crop(img, roi, 256), roi, (h, w))
    full = np.zeros((h, w), np.float32)
    full[y0:y0 + back.shape[0], x0:x0 + back.shape[1]] = back
    inside = full > 0.5
    iou = (inside & (img > 0.5)).sum() / (inside | (img > 0.5)).sum()
    assert iou > 0.97


def test_roi_map_outside_the_image_is_clipped():
    back, (x0, y0) = roi_map_to_image(np.ones((256, 256), np.float32), Roi(-10.0, 5.0, 40.0), (50, 50))
    assert (x0, y0) == (0, 0) and back.shape == (25, 10)
    empty, _ = roi_map_to_image(np.ones((256, 256), np.float32), Roi(-100.0, 5.0, 40.0), (50, 50))
    assert empty.size == 0


def test_overlapping_maps_get_one_owner_per_pixel():
    a = np.full((20, 20), 0.9, np.float32)
    b = np.full((20, 20), 0.6, np.float32)
    masks = assign_pixels([(a, (0, 0)), (b, (10, 0))], (20, 40), "x")
    assert masks[0].binary()[:, 10:20].all() and not masks[1].binary()[:, 10:20].any()
    assert masks[1].binary()[:, 20:30].all()


# -- users' masks -------------------------------------------------------------------------------

H, W = 60, 80


def _people():
    """Two people: one at x ~ 20, one at x ~ 60 (coco17 points on a vertical line)."""
    out = []
    for x in (20.0, 60.0):
        xy = np.stack([np.full(17, x), np.linspace(5, 55, 17)], 1)
        out.append(Keypoints2D("coco17", xy, np.ones(17)))
    return out


def _save(path, arr, mode=None):
    Image.fromarray(arr.astype(np.uint8), mode).save(path)
    return path


def test_binary_mask_of_the_image_is_split_between_the_people(tmp_path):
    m = np.zeros((H, W), np.uint8)
    m[:, 10:30] = 255
    m[:, 50:70] = 255
    _save(tmp_path / "photo.png", m)
    res = read_user_masks(tmp_path, "/imgs/photo.jpg", (H, W), _people())
    assert res.warning is None
    left, right = (mk.binary() for mk in res.masks)
    assert left[:, 10:30].all() and not left[:, 50:70].any()
    assert right[:, 50:70].all() and not right[:, 10:30].any()
    assert res.masks[0].source == "user"


def test_label_mask_regions_go_to_the_people_inside_them(tmp_path):
    m = np.zeros((H, W), np.uint8)
    m[:, 50:70] = 1  # the right person's label first
    m[:, 10:30] = 2
    pal = Image.fromarray(m, "P")
    pal.putpalette([0, 0, 0, 255, 0, 0, 0, 255, 0] + [0] * (256 * 3 - 9))
    pal.save(tmp_path / "photo_mask.png")
    res = read_user_masks(tmp_path, "photo.jpg", (H, W), _people())
    assert res.masks[0].binary()[:, 10:30].all() and res.masks[1].binary()[:, 50:70].all()


def test_one_file_per_person_and_a_single_file(tmp_path):
    a = np.zeros((H, W), np.uint8)
    a[:, 50:70] = 1
    b = np.zeros((H, W), np.uint8)
    b[:, 10:30] = 1
    _save(tmp_path / "photo_0.png", a)
    _save(tmp_path / "photo_1.png", b)
    res = read_user_masks(tmp_path, "photo.jpg", (H, W), _people())
    assert res.masks[0].binary()[:, 10:30].all() and res.masks[1].binary()[:, 50:70].all()
    one = read_user_masks(tmp_path / "photo_0.png", "whatever.jpg", (H, W), _people()[1:])
    assert one.masks[0].binary()[:, 50:70].all()


def test_rgb_colour_labels_and_a_region_without_anyone(tmp_path):
    m = np.zeros((H, W, 3), np.uint8)
    m[:, 10:30] = (255, 0, 0)
    m[:, 50:70] = (0, 0, 255)
    m[0:5, 74:80] = (0, 255, 0)  # nobody's points in it: left out
    _save(tmp_path / "photo.png", m, "RGB")
    res = read_user_masks(tmp_path, "photo.jpg", (H, W), _people())
    assert res.masks[0].area() == 20 * H and res.masks[1].area() == 20 * H


@pytest.mark.parametrize("case, match", [
    ("missing", "no mask for photo.jpg"),
    ("size", "is 40x30 px but the image is 80x60"),
    ("empty", "is empty"),
    ("corrupt", "cannot decode mask"),
])
def test_unusable_masks_give_one_line_and_no_masks(tmp_path, case, match):
    if case == "size":
        _save(tmp_path / "photo.png", np.full((30, 40), 255))
    elif case == "empty":
        _save(tmp_path / "photo.png", np.zeros((H, W)))
    elif case == "corrupt":
        (tmp_path / "photo.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    res = read_user_masks(tmp_path, "photo.jpg", (H, W), _people())
    assert res.masks == [None, None]
    assert res.warning is not None and match in res.warning and "\n" not in res.warning
    assert "fitting without a mask" in res.warning
    if case != "missing":
        assert "photo.png" in res.warning


def test_mask_png_round_trip_through_the_user_mask_reader(tmp_path):
    from smplify.io.mask_png import write_mask_png

    people = _people()
    full = [np.zeros((H, W), np.float32) for _ in people]
    full[0][:, 10:30] = 0.9
    full[1][:, 25:70] = 0.7  # overlaps the first: the first (higher) keeps 25..30
    people = [p.with_mask(PersonMask.from_full(f, "test")) for p, f in zip(people, full)]
    path = write_mask_png(tmp_path / "photo.png", people, (H, W))
    labels = np.asarray(Image.open(path))
    assert labels.dtype == np.uint8 and set(np.unique(labels)) == {0, 1, 2}
    assert (labels[:, 10:30] == 1).all() and (labels[:, 30:70] == 2).all()
    back = read_user_masks(tmp_path, "photo.jpg", (H, W), [p.with_mask(None) for p in people])
    assert back.warning is None
    assert back.masks[0].binary()[:, 10:30].all() and back.masks[1].binary()[:, 30:70].all()


def test_attach_user_masks_keeps_people_on_a_bad_mask(tmp_path):
    from smplify.detectors.user_masks import attach_user_masks

    _save(tmp_path / "photo.png", np.zeros((H, W)))
    people, warning = attach_user_masks(_people(), tmp_path, "photo.jpg", (H, W))
    assert warning and all(p.mask is None for p in people) and len(people) == 2
