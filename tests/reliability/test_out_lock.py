"""Two smplify runs on one --out: the second stops at once with one line naming the folder, for
photos and for a video (whose checkpoints the first run owns), and runs once the first is done.

The first run is stood in for by a second process holding the folder's lock, so the test does not
depend on how long a fit takes."""

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from bad_input_corpus import COCO17, FAST, _csv, _rows

ROOT = Path(__file__).resolve().parents[2]
HOLD = ("import sys; from smplify.util.out_lock import out_lock\n"
        "with out_lock(sys.argv[1]):\n    print('held', flush=True); sys.stdin.read()\n")


def _smplify(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "smplify.cli.main", *argv], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)


@pytest.fixture
def holder():
    """Start a process that holds ``out``'s lock until the returned stop function is called."""
    procs = []

    def start(out: Path):
        p = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True, cwd=ROOT)
        assert p.stdout.readline().strip() == "held"
        procs.append(p)

        def stop():
            p.stdin.close()
            p.wait(timeout=60)
        return stop

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()


def _photo(d: Path) -> list[str]:
    img = np.full((480, 640, 3), 128, np.uint8)
    cv2.imwrite(str(d / "good.jpg"), img)
    (d / "k.csv").write_text(_csv(_rows(xy=COCO17)))
    return [str(d / "good.jpg"), "--keypoints", str(d / "k.csv"), "--layout", "coco17", *FAST]


def test_a_second_photo_run_on_a_locked_out_stops_then_runs_after(tmp_path, holder):
    out = tmp_path / "out"
    stop = holder(out)
    r = _smplify(*_photo(tmp_path), "--out", str(out))
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr
    assert any("another smplify run is writing to" in ln and str(out) in ln for ln in lines), r.stderr
    assert not list(out.rglob("result.json"))
    stop()
    r = _smplify(*_photo(tmp_path), "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    assert list(out.rglob("result.json"))
    assert not (out / ".smplify.lock").exists()  # removed when the run ends


def test_a_second_video_run_on_a_locked_out_stops_before_touching_checkpoints(tmp_path, holder):
    video = ROOT / "samples" / "pose2sim_single_person.mp4"
    if not video.exists():
        pytest.skip("samples/pose2sim_single_person.mp4 is not in this checkout")
    out = tmp_path / "out"
    holder(out)
    r = _smplify(str(video), "--end", "2", "--no-overlay", *FAST, "--out", str(out))
    assert r.returncode != 0
    assert "another smplify run is writing to" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert [p.name for p in out.rglob("*") if p.is_file() and p.name != ".smplify.lock"] == []
