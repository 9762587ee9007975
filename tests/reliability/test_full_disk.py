"""A full disk (an injected ENOSPC) during writes: one clear error naming the output folder and
"no space left", no temporary file and no torn file left, the files written before it intact.
(tests/benchmarks/bench_full_disk.py does the same on a real, filled tmpfs.)"""

from __future__ import annotations

import errno
import sys
from pathlib import Path

import numpy as np
import pytest

import smplify.util.atomic as atomic
from smplify.errors import OutputError

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "video"))
sys.path.insert(0, str(ROOT / "tests" / "reliability"))
from unreadable import unreadable_files  # noqa: E402


def _disk_fills_after(monkeypatch, n_files: int) -> None:
    """The atomic writer's ``n_files + 1``-th file (and every later one) hits ENOSPC mid-write."""
    calls = {"n": 0}
    real_open = open

    class _Full:
        def __init__(self, f):
            self.f = f

        def write(self, data):
            self.f.write(data[: len(data) // 2])  # part of it lands, as on a real disk
            self.f.flush()
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, name):
            return getattr(self.f, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    def fake_open(path, mode="r", *a, **k):
        f = real_open(path, mode, *a, **k)
        calls["n"] += 1
        return _Full(f) if calls["n"] > n_files else f

    monkeypatch.setattr(atomic, "open", fake_open, raising=False)


def _leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.rglob("*") if p.is_file() and (p.name.startswith(".") or ".tmp" in p.name))


def _unloadable(out: Path) -> list[str]:
    return [p.name for p in unreadable_files(out)]


def test_enospc_mid_write_keeps_the_old_file_and_names_the_folder(tmp_path, monkeypatch):
    target = tmp_path / "result.json"
    atomic.atomic_write_text(target, '{"old": 1}')
    _disk_fills_after(monkeypatch, 0)
    with pytest.raises(OutputError) as e:
        atomic.atomic_write_text(target, '{"new": 2}')
    assert "no space left" in str(e.value) and repr(str(tmp_path)) in str(e.value)
    assert target.read_text() == '{"old": 1}' and _leftovers(tmp_path) == []


def test_enospc_in_the_replace_is_one_clear_error(tmp_path, monkeypatch):
    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(src))

    monkeypatch.setattr(atomic.os, "replace", full)
    with pytest.raises(OutputError, match="no space left in output folder"):
        atomic.atomic_save_npz(tmp_path / "a.npz", {"x": np.zeros(3)})
    assert list(tmp_path.iterdir()) == []


def test_a_video_the_encoder_could_not_finish_is_not_moved_into_place(tmp_path, monkeypatch):
    from smplify.io import video_writer

    w = video_writer.VideoWriter(tmp_path / "overlay.mp4", 10)
    for i in range(4):
        w.write(np.full((64, 96, 3), 40 * i, np.uint8))
    w._writer.release()  # what a full disk leaves: the frames and index never reached the file
    w._tmp.write_bytes(b"\0" * 100)

    class _Free0:
        f_bavail, f_frsize = 0, 4096

    monkeypatch.setattr(video_writer.os, "statvfs", lambda p: _Free0)
    monkeypatch.setattr(w, "_writer", type("R", (), {"release": lambda self: None})())
    with pytest.raises(OutputError, match="no space left"):
        w.close()
    assert list(tmp_path.iterdir()) == []


def test_photo_run_on_a_full_disk_one_line_and_nothing_half_written(tmp_path, monkeypatch, capsys):
    from smplify.cli.main import main

    out = tmp_path / "out"
    _disk_fills_after(monkeypatch, 2)  # result.json and result.npz land, the next file does not
    rc = main([str(ROOT / "samples" / "skier.jpg"), "--out", str(out), "--hypotheses", "1", "--retrieved", "0",
               "--max-iters", "2", "--pose-prior", "l2"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("smplify:")]
    assert rc == 1 and len(err) == 1, err
    assert "no space left" in err[0] and str(out) in err[0]
    assert _leftovers(out) == [] and _unloadable(out) == []
    assert (out / "result.json").is_file() or any(out.rglob("result.json"))


@pytest.mark.parametrize("overlay", [False, True])
def test_video_run_on_a_full_disk_then_a_rerun_finishes_it(tmp_path, monkeypatch, overlay):
    import synth

    from smplify.video.run import fit_video

    synth.write_frames(tmp_path / "frames", 8)
    clip = tmp_path / "frames"
    cfg, seq = synth.fast_configs()
    kw = dict(window=4, config=cfg, sequence=seq, overlay=overlay, renderer="software", progress=False)
    out = tmp_path / "out"
    _disk_fills_after(monkeypatch, 7)  # run.json, window 0 (4 frames, checkpoint), one more frame
    with pytest.raises(OutputError, match="no space left") as e:
        fit_video(clip, out, detector=synth.SyntheticDetector(synth.people_keypoints(8, 2)), **kw)
    assert str(out) in str(e.value)
    assert _leftovers(out) == [] and _unloadable(out) == []
    monkeypatch.undo()
    s = fit_video(clip, out, detector=synth.SyntheticDetector(synth.people_keypoints(8, 2)), **kw)
    assert s["windows"] == 2 and s["windows_resumed"] == 1 and s["fitted_frames_this_run"] == 4
    assert _leftovers(out) == [] and (out / "track_0.npz").is_file()
    assert (out / "overlay.mp4").is_file() == overlay


def test_an_overlay_whose_file_cannot_be_finished_reports_it_instead_of_hanging(tmp_path, monkeypatch):
    """The encoder's close failing after the last frame (a full disk) is raised by close(), which
    must not wait for a second end-of-frames marker."""
    import threading

    from smplify.camera import Camera
    from smplify.io import video_writer
    from smplify.video.overlay import OverlayWriter

    def full(self, *exc):
        raise OutputError(f"no space left in output folder {str(tmp_path)!r}")

    monkeypatch.setattr(video_writer.VideoWriter, "__exit__", full)
    ovl = OverlayWriter(tmp_path / "overlay.mp4", 10.0, None, Camera.from_fov(64, 48, 55.0), scale=1.0)
    ovl.add(0, None, [])
    box = {}
    t = threading.Thread(target=_close, args=(ovl, box), daemon=True)
    t.start()
    t.join(timeout=30)
    assert not t.is_alive(), "close() hung after the encoder failed"
    assert "no space left" in str(box.get("error"))


def _close(ovl, box):
    try:
        ovl.close()
    except OutputError as e:
        box["error"] = e
