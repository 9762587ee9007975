"""``smplify IMAGE --mask FILE_OR_DIR|auto``: users' masks reach the people and mask.png; bad ones
give one line and the fit goes on."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from smplify.cli.main import main

FAST = ["--pose-prior", "l2", "--no-capsules", "--hypotheses", "1", "--retrieved", "0", "--no-render"]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A grey 480x640 image and a CSV of one standing COCO-17 person on it (x ~ 200-280)."""
    d = tmp_path_factory.mktemp("mask_cli")
    img = d / "person.png"
    Image.fromarray(np.full((640, 480, 3), 128, np.uint8)).save(img)
    xy = np.array([[240, 120], [232, 112], [248, 112], [224, 116], [256, 116], [210, 170], [270, 170],
                   [200, 240], [280, 240], [196, 300], [284, 300], [222, 320], [258, 320], [220, 420],
                   [260, 420], [218, 520], [262, 520]], float)
    csv = d / "person.csv"
    np.savetxt(csv, np.c_[xy, np.ones(17)], delimiter=",", fmt="%.3f")
    return d, img, csv


@pytest.mark.slow
def test_user_mask_is_used_and_written(scene, tmp_path, capsys):
    d, img, csv = scene
    mask = np.zeros((640, 480), np.uint8)
    mask[100:540, 190:290] = 255
    Image.fromarray(mask).save(tmp_path / "person.png")
    out = tmp_path / "out"
    rc = main([str(img), "--keypoints", str(csv), "--layout", "coco17", "--mask", str(tmp_path), "--out", str(out)]
              + FAST)
    assert rc == 0
    labels = np.asarray(Image.open(out / "person" / "mask.png"))
    assert labels.shape == (640, 480)
    assert (labels[100:540, 190:290] == 1).all() and labels.sum() == 440 * 100
    assert "note" not in capsys.readouterr().err


@pytest.mark.slow
def test_unusable_mask_is_one_note_and_the_fit_goes_on(scene, tmp_path, capsys):
    d, img, csv = scene
    Image.fromarray(np.zeros((640, 480), np.uint8)).save(tmp_path / "empty.png")
    out = tmp_path / "out"
    rc = main([str(img), "--keypoints", str(csv), "--layout", "coco17", "--mask", str(tmp_path / "empty.png"),
               "--out", str(out)] + FAST)
    assert rc == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "empty.png" in err[0] and "fitting without a mask" in err[0]
    assert (out / "person" / "result.json").is_file() and not (out / "person" / "mask.png").exists()


@pytest.mark.parametrize("mask, match", [("missing.png", "does not exist"), ("auto", "--mask auto")])
def test_bad_mask_arguments_fail_before_fitting(scene, tmp_path, capsys, mask, match):
    d, img, csv = scene
    arg = mask if mask == "auto" else str(tmp_path / mask)
    out = tmp_path / "out"
    rc = main([str(img), "--keypoints", str(csv), "--layout", "coco17", "--mask", arg, "--out", str(out)] + FAST)
    assert rc != 0
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1
    assert not (out / "person").exists()
