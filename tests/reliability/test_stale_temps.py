"""A SIGKILL mid-write leaves a temporary file; the next write of the same file removes it,
and leaves alone the temporary files of processes still running."""

import os
import signal
import subprocess
import sys

from smplify.util.atomic import atomic_write_text


def test_killed_writers_temp_is_swept_live_ones_kept(tmp_path):
    code = ("import sys, time; from pathlib import Path; from smplify.util.atomic import atomic_path\n"
            "with atomic_path(Path(sys.argv[1])) as t:\n    t.write_text('half'); print(t, flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "result.json")], stdout=subprocess.PIPE,
                            text=True)
    left = tmp_path / proc.stdout.readline().strip().split("/")[-1]
    assert left.exists()
    live = tmp_path / f".result.{os.getpid()}.abc.json.tmp.json"
    live.write_text("in flight")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert left.exists()  # what SIGKILL leaves behind
    atomic_write_text(tmp_path / "result.json", "{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["result.json", live.name])
