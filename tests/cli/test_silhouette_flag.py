"""--silhouette and --clothing without masks are one clear line and write nothing."""

import cv2
import numpy as np
import pytest

from smplify.cli.main import main


@pytest.mark.parametrize("flag", ["--silhouette", "--clothing"])
def test_mask_flags_without_a_mask_are_a_one_line_error(tmp_path, capsys, flag):
    cv2.imwrite(str(tmp_path / "a.jpg"), np.full((64, 64, 3), 128, np.uint8))
    assert main([str(tmp_path / "a.jpg"), flag, "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and "--mask auto" in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("flag", ["--silhouette", "--clothing"])
@pytest.mark.parametrize("mask", [[], ["--mask", "auto"]])
def test_mask_flags_on_a_video_are_one_line_naming_the_fix(tmp_path, capsys, flag, mask):
    from pathlib import Path

    video = Path(__file__).resolve().parents[2] / "samples" / "pose2sim_single_person.mp4"
    assert main([str(video), flag, *mask, "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and "images only" in err[0] and f"drop {flag}" in err[0]
    assert "give --mask" not in err[0]          # not advice that a video cannot follow
    assert not (tmp_path / "o").exists()
