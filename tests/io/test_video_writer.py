"""VideoWriter: a codec that opens, frames that read back, atomic file, clear errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from smplify.errors import OutputError, ShapeError
from smplify.io.video_writer import AUTO_CODECS, VideoWriter


def frames(n=6, w=64, h=48):
    return [np.full((h, w, 3), 30 * i, np.uint8) for i in range(n)]


def test_write_and_read_back(tmp_path):
    path = tmp_path / "overlay.mp4"
    with VideoWriter(path, fps=10, quiet=True) as w:
        for f in frames():
            w.write(f)
    assert w.codec in AUTO_CODECS and w.frames == 6
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 6
    assert [p.name for p in tmp_path.iterdir()] == ["overlay.mp4"]


def test_mp4v_forced_and_size_checks(tmp_path):
    w = VideoWriter(tmp_path / "a.mp4", fps=5, size=(64, 48), codec="mp4v", quiet=True)
    assert w.codec == "mp4v" and not w.browser_playable
    with pytest.raises(ShapeError, match="expected 64x48"):
        w.write(np.zeros((40, 64, 3), np.uint8))
    with pytest.raises(ShapeError, match="uint8"):
        w.write(np.zeros((48, 64, 3), np.float32))
    w.close()


def test_error_inside_block_leaves_no_file(tmp_path):
    with pytest.raises(RuntimeError):
        with VideoWriter(tmp_path / "b.mp4", fps=5, quiet=True) as w:
            w.write(frames(1)[0])
            raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []


def test_unwritable_folder(tmp_path):
    with pytest.raises(OutputError, match="missing"):
        VideoWriter(tmp_path / "missing" / "c.mp4", fps=5, size=(64, 48))
