"""SIGKILL at random points of a photo batch, then a rerun on the same ``--out``: is the output
identical to an uninterrupted run?

A folder of photos (the skier, flipped and rescaled into distinct images) is fitted once without
interruption (the reference). Then, ``--trials`` times: the same command on a fresh ``--out`` is
killed with SIGKILL after a random delay (uniform over 0.3 s to 90 % of the reference's wall time), the files it
left are checked (no torn ``result.json``: every one parses), and the command is rerun to its end.
The rerun's files must be the reference's: the same names, every JSON document equal with its
timings removed, every other file byte-identical, and no temporary file left over.

    python tests/benchmarks/bench_kill.py                 # 20 kills, 4 photos
    python tests/benchmarks/bench_kill.py --trials 5 --photos 3
    python tests/benchmarks/bench_kill.py --video          # 20 kills of a windowed video run

``--video``: the sample video's first ``--frames`` frames in windows of ``--window``, the trials
alternating with and without ``overlay.mp4`` (one reference each). A rerun resumes from the
checkpoints the kill left; besides the files, it must resume exactly the windows whose checkpoints
were complete (none lost, none fitted twice: ``summary.json``'s ``windows_resumed`` and
``fitted_frames_this_run``). ``.npz`` files are compared array by array (their zip members carry
the write time), ``summary.json`` without the keys that describe one run (timings, how many
windows it resumed).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "reliability"))
from unreadable import unreadable_files  # noqa: E402
# What describes one process, not the output: timings, and how much of the work a resumed run did.
_RUN_KEYS = {"timings", "seconds", "windows_resumed", "fitted_frames_this_run", "fit_seconds",
             "fit_cpu_seconds", "fit_fps", "fit_fps_cpu", "fps", "overlay"}
FLAGS = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2"]


def _photos(d: Path, n: int) -> None:
    img = cv2.imread(str(ROOT / "samples" / "skier.jpg"))
    for i in range(n):
        v = cv2.flip(img, 1) if i % 2 else img
        s = 1.0 - 0.1 * (i // 2)
        cv2.imwrite(str(d / f"photo_{i}.jpg"), cv2.resize(v, None, fx=s, fy=s))


def _cmd(inp: Path, out: Path) -> list[str]:
    return [str(Path(sys.executable).with_name("smplify")), str(inp), "--out", str(out), *FLAGS]


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in _RUN_KEYS}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def snapshot(out: Path) -> dict[str, object]:
    """relative path -> JSON document without timings, or the file's bytes."""
    snap = {}
    for p in sorted(out.rglob("*")):
        if p.is_file():
            rel = str(p.relative_to(out))
            if p.suffix == ".json":
                snap[rel] = _strip(json.loads(p.read_text()))
            elif p.suffix == ".npz":
                with np.load(p, allow_pickle=False) as z:
                    snap[rel] = {k: z[k].tobytes() + str(z[k].dtype).encode() + str(z[k].shape).encode()
                                 for k in z.files}
            else:
                snap[rel] = p.read_bytes()
    return snap


def _torn(out: Path) -> list[str]:
    """The JSON documents that do not parse and the ``.npz`` files that do not load under ``out``."""
    return [str(p) for p in unreadable_files(out)]


def _kill_after(cmd: list[str], delay: float) -> bool:
    """Start ``cmd``, SIGKILL it after ``delay`` s; False when it had already finished."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(delay)
    killed = proc.poll() is None
    if killed:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    return killed


def _compare(snap: dict, ref: dict, label: str) -> tuple[bool, list[str]]:
    extra = sorted(set(snap) - set(ref))
    same = snap.keys() == ref.keys() and all(snap[r] == ref[r] for r in ref)
    if not same:
        diff = sorted(r for r in ref if snap.get(r) != ref[r])[:3]
        print(f"  {label}: differs in {diff}, extra {extra[:3]}")
    return same, extra


def photo_bench(a, rng: random.Random, work: Path) -> None:
    inp = work / "in"
    inp.mkdir()
    _photos(inp, a.photos)
    t0 = time.perf_counter()
    subprocess.run(_cmd(inp, work / "ref"), check=True, capture_output=True)
    t_ref = time.perf_counter() - t0
    ref = snapshot(work / "ref")
    n_same = n_torn = killed_done = 0
    leftovers: list[str] = []
    for k in range(a.trials):
        out = work / f"o{k}"
        delay = rng.uniform(0.3, 0.9 * t_ref)
        killed_done += not _kill_after(_cmd(inp, out), delay)
        n_torn += bool(_torn(out)) if out.exists() else 0
        subprocess.run(_cmd(inp, out), check=True, capture_output=True)
        same, extra = _compare(snapshot(out), ref, f"trial {k}: killed at {delay:.1f} s")
        n_same += same
        leftovers += extra
    print(f"bench_kill: {a.photos} photos, reference run {t_ref:.1f} s; {a.trials} SIGKILLs at uniform "
          f"random times ({killed_done} came after the run had finished)")
    print(f"torn JSON after a kill: {n_torn} of {a.trials}; rerun identical to the reference: "
          f"{n_same} of {a.trials}; leftover files after reruns: {len(leftovers)} {leftovers[:3]}")


VIDEO = ROOT / "samples" / "pose2sim_single_person.mp4"


def _video_cmd(out: Path, a, overlay: bool) -> list[str]:
    return [str(Path(sys.executable).with_name("smplify")), str(VIDEO), "--out", str(out), "--end", str(a.frames),
            "--window", str(a.window), "--max-iters", "3", *([] if overlay else ["--no-overlay"])]


def _windows_done(run: Path, n_win: int) -> int:
    """The complete checkpoints from window 0 on: the windows a resume must skip."""
    from smplify.video.checkpoint import WindowCheckpoint, checkpoint_path

    done = 0
    while done < n_win and WindowCheckpoint.load(checkpoint_path(run, done)) is not None:
        done += 1
    return done


def video_bench(a, rng: random.Random, work: Path) -> None:
    refs, t_ref = {}, {}
    for ovl in (False, True):
        t0 = time.perf_counter()
        subprocess.run(_video_cmd(work / f"ref{int(ovl)}", a, ovl), check=True, capture_output=True)
        t_ref[ovl] = time.perf_counter() - t0
        refs[ovl] = snapshot(work / f"ref{int(ovl)}")
    n_win = -(-a.frames // a.window)
    n_same = n_torn = killed_done = n_books = 0
    leftovers: list[str] = []
    resumed = []
    for k in range(a.trials):
        ovl = bool(k % 2)
        out = work / f"o{k}"
        run = out / VIDEO.stem
        delay = rng.uniform(0.3, 0.9 * t_ref[ovl])
        killed_done += not _kill_after(_video_cmd(out, a, ovl), delay)
        n_torn += bool(_torn(out)) if out.exists() else 0
        done = _windows_done(run, n_win) if run.exists() else 0
        subprocess.run(_video_cmd(out, a, ovl), check=True, capture_output=True)
        s = json.loads((run / "summary.json").read_text())
        books = (s["windows_resumed"] == done and s["windows"] == n_win
                 and s["fitted_frames_this_run"] == max(0, a.frames - done * a.window))
        n_books += books
        resumed.append(done)
        same, extra = _compare(snapshot(out), refs[ovl], f"trial {k} (overlay {ovl}): killed at {delay:.1f} s "
                                                          f"after {done} windows")
        if not books:
            print(f"  trial {k}: {done} checkpoints, summary says resumed {s['windows_resumed']}, "
                  f"fitted {s['fitted_frames_this_run']} frames")
        n_same += same
        leftovers += extra
    print(f"bench_kill --video: {a.frames} frames in {n_win} windows of {a.window}; reference runs "
          f"{t_ref[False]:.1f} s (no overlay), {t_ref[True]:.1f} s (overlay); {a.trials} SIGKILLs at uniform random "
          f"times, alternating ({killed_done} came after the run had finished); windows complete at the kill: "
          f"{resumed}")
    print(f"torn JSON/npz after a kill: {n_torn} of {a.trials}; rerun resumed exactly the complete windows: "
          f"{n_books} of {a.trials}; rerun identical to the reference: {n_same} of {a.trials}; "
          f"leftover files after reruns: {len(leftovers)} {leftovers[:3]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--photos", type=int, default=4)
    ap.add_argument("--video", action="store_true", help="kill video runs instead of photo batches")
    ap.add_argument("--frames", type=int, default=24, help="--video: frames of the sample video")
    ap.add_argument("--window", type=int, default=4, help="--video: frames per window")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    work = Path(tempfile.mkdtemp(prefix="smplify-kill-"))
    try:
        (video_bench if a.video else photo_bench)(a, rng, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
