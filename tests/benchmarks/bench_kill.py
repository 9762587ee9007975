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

ROOT = Path(__file__).resolve().parents[2]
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
        return {k: _strip(v) for k, v in x.items() if k not in ("timings", "seconds")}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def snapshot(out: Path) -> dict[str, object]:
    """relative path -> JSON document without timings, or the file's bytes."""
    snap = {}
    for p in sorted(out.rglob("*")):
        if p.is_file():
            rel = str(p.relative_to(out))
            snap[rel] = _strip(json.loads(p.read_text())) if p.suffix == ".json" else p.read_bytes()
    return snap


def _torn(out: Path) -> list[str]:
    bad = []
    for p in out.rglob("*.json"):
        try:
            json.loads(p.read_text())
        except ValueError:
            bad.append(str(p))
    return bad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--photos", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    work = Path(tempfile.mkdtemp(prefix="smplify-kill-"))
    try:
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
            proc = subprocess.Popen(_cmd(inp, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(delay)
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
            else:
                killed_done += 1
            proc.wait()
            n_torn += bool(_torn(out)) if out.exists() else 0
            subprocess.run(_cmd(inp, out), check=True, capture_output=True)
            snap = snapshot(out)
            extra = sorted(set(snap) - set(ref))
            leftovers += extra
            same = snap.keys() == ref.keys() and all(snap[r] == ref[r] for r in ref)
            n_same += same
            if not same:
                diff = sorted(r for r in ref if snap.get(r) != ref[r])[:3]
                print(f"  trial {k}: killed at {delay:.1f} s: differs in {diff}, extra {extra[:3]}")
        print(f"bench_kill: {a.photos} photos, reference run {t_ref:.1f} s; {a.trials} SIGKILLs at uniform "
              f"random times ({killed_done} came after the run had finished)")
        print(f"torn JSON after a kill: {n_torn} of {a.trials}; rerun identical to the reference: "
              f"{n_same} of {a.trials}; leftover files after reruns: {len(leftovers)} {leftovers[:3]}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
