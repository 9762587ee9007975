"""--silhouette and --clothing without masks are one clear line and write nothing."""

import cv2
import numpy as np

from smplify.cli.main import main


def test_silhouette_without_a_mask_is_a_one_line_error(tmp_path, capsys):
    cv2.imwrite(str(tmp_path / "a.jpg"), np.full((64, 64, 3), 128, np.uint8))
    assert main([str(tmp_path / "a.jpg"), "--silhouette", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--silhouette" in err[0] and "--mask auto" in err[0]
    assert not (tmp_path / "o").exists()


def test_clothing_without_a_mask_is_a_one_line_error(tmp_path, capsys):
    cv2.imwrite(str(tmp_path / "a.jpg"), np.full((64, 64, 3), 128, np.uint8))
    assert main([str(tmp_path / "a.jpg"), "--clothing", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--clothing" in err[0] and "--mask auto" in err[0]
    assert not (tmp_path / "o").exists()
