"""Frame sources: folders, lists, globs, videos; --every/--start/--end; broken frames; prefetch."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synth  # noqa: E402

from smplify.errors import ConfigError, InputFileError  # noqa: E402
from smplify.video.inputs import FrameSource, Prefetcher, is_video_input  # noqa: E402


def test_folder_natural_order_and_selection(tmp_path):
    d = tmp_path / "f"
    d.mkdir()
    import cv2

    for i in (1, 2, 10):  # natural sort: 1, 2, 10 (not 1, 10, 2)
        cv2.imwrite(str(d / f"img{i}.png"), synth.frame_image(i))
    src = FrameSource(d)
    got = [synth.read_stamp(f.image) for f in src.frames()]
    assert got == [1, 2, 10]
    src = FrameSource(d, every=2)
    assert src.indices == [0, 2]
    assert [f.index for f in src.frames()] == [0, 2]
    assert FrameSource(d, start=1, end=2).indices == [1]


def test_list_file_and_glob(tmp_path):
    paths = synth.write_frames(tmp_path / "f", 4)
    lst = tmp_path / "frames.txt"
    lst.write_text("# frames\n" + "\n".join(f"f/{p.name}" for p in paths[::-1]) + "\n\n")
    assert [synth.read_stamp(f.image) for f in FrameSource(lst).frames()] == [3, 2, 1, 0]
    g = FrameSource(str(tmp_path / "f" / "frame_000[12].png"))
    assert [synth.read_stamp(f.image) for f in g.frames()] == [1, 2]
    assert is_video_input(str(tmp_path / "f" / "*.png")) and is_video_input(str(lst))
    assert is_video_input("clip.MP4") and not is_video_input("photo.jpg")


def test_video_decoding_every_start_end_and_resume(tmp_path):
    v = synth.write_video(tmp_path / "v.avi", 12)
    src = FrameSource(v, every=3, start=1, end=11)
    assert src.kind == "video" and (src.width, src.height) == (synth.W, synth.H)
    assert src.indices == [1, 4, 7, 10]
    frames = list(src.frames())
    assert [f.index for f in frames] == [1, 4, 7, 10]
    assert [synth.read_stamp(f.image) for f in frames] == [1, 4, 7, 10]
    assert [f.index for f in src.frames(skip_before=5)] == [7, 10]


def test_broken_image_is_an_error_frame_not_a_crash(tmp_path):
    paths = synth.write_frames(tmp_path / "f", 4, ext=".jpg")
    paths[2].write_bytes(b"\xff\xd8\xff\xe0 this is not a jpeg")
    frames = list(FrameSource(tmp_path / "f").frames())
    assert [f.error is None for f in frames] == [True, True, False, True]
    assert "frame_0002.jpg" in frames[2].error and frames[2].image is None


def test_bad_arguments_name_the_fix(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        FrameSource(tmp_path / "missing.mp4")
    with pytest.raises(InputFileError, match="no image files"):
        FrameSource(tmp_path)
    synth.write_frames(tmp_path / "f", 2)
    with pytest.raises(ConfigError, match="--every"):
        FrameSource(tmp_path / "f", every=0)
    with pytest.raises(ConfigError, match="select no frames"):
        FrameSource(tmp_path / "f", start=5)


class _FailingDetector:
    def detect(self, image, image_path=None):
        i = synth.read_stamp(image)
        if i == 1:
            raise RuntimeError("boom")
        return [i]


def test_prefetcher_detects_ahead_and_marks_failures(tmp_path):
    synth.write_frames(tmp_path / "f", 4)
    with Prefetcher(FrameSource(tmp_path / "f").frames(), _FailingDetector(), depth=2) as pf:
        frames = list(pf)
    assert [f.people for f in frames] == [[0], None, [2], [3]]
    assert "boom" in frames[1].error and frames[1].image is not None


def test_prefetcher_close_stops_early(tmp_path):
    synth.write_frames(tmp_path / "f", 6)
    pf = Prefetcher(FrameSource(tmp_path / "f").frames(), None, depth=1)
    first = next(iter(pf))
    pf.close()
    assert first.index == 0 and not pf._thread.is_alive()
    assert isinstance(first.image, np.ndarray)
