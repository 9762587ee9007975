"""A real full disk: photo batches and video runs whose ``--out`` is on a small tmpfs, filled up
to leave ``free`` KiB, for a range of ``free``, so that the disk fills at a different file each time.

Each run must either finish (exit 0) or stop with exit 1 and one ``smplify: error:`` line that
names the output folder and says "no space left", and leave no temporary file and no file that
does not load (JSON that does not parse, ``.npz`` that does not load, an ``.mp4`` OpenCV cannot
open). Needs root (``mount -t tmpfs``); prints why and stops otherwise.

    python tests/benchmarks/bench_full_disk.py
    python tests/benchmarks/bench_full_disk.py --free 40,300
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "reliability"))
from unreadable import unreadable_files  # noqa: E402
SMPLIFY = str(Path(sys.executable).with_name("smplify"))
PHOTO = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2"]
VIDEO = [str(ROOT / "samples" / "pose2sim_single_person.mp4"), "--end", "8", "--window", "4", "--max-iters", "3"]


def _broken(out: Path) -> list[str]:
    """Temporary files, and files that do not load, under ``out``."""
    bad = []
    for p in sorted(out.rglob("*")):
        if not p.is_file():
            continue
        if ".tmp" in p.name or p.name.startswith("."):
            bad.append(p.name)
            continue
    return bad + [p.name for p in unreadable_files(out, media=True)]


def _fill(mnt: Path, free_kib: int) -> None:
    for p in mnt.iterdir():
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    st = shutil.disk_usage(mnt)
    (mnt / "fill").write_bytes(b"\0" * max(0, st.free - free_kib * 1024))


def _one(mnt: Path, free_kib: int, args: list[str]) -> tuple[str, list[str]]:
    _fill(mnt, free_kib)
    out = mnt / "out"
    r = subprocess.run([SMPLIFY, *args, "--out", str(out)], capture_output=True, text=True)
    errs = [ln for ln in r.stderr.splitlines() if ln.startswith("smplify: error:")]
    if r.returncode == 0:
        verdict = "finished"
    elif (r.returncode == 1 and len(errs) == 1 and "no space left" in errs[0]
          and str(out) in errs[0] and "Traceback" not in r.stderr):
        verdict = "clear error"
    else:
        verdict = f"BAD exit {r.returncode}: {(errs or r.stderr.splitlines()[-1:])}"
    return verdict, (_broken(out) if out.exists() else [])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--free", default="0,40,120,250,400,700,1200", help="KiB left free, comma-separated")
    ap.add_argument("--size", default="4m", help="tmpfs size")
    a = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="smplify-full-"))
    mnt = work / "disk"
    mnt.mkdir()
    inp = work / "in"
    inp.mkdir()
    img = cv2.imread(str(ROOT / "samples" / "skier.jpg"))
    for i in range(3):
        cv2.imwrite(str(inp / f"photo_{i}.jpg"), cv2.flip(img, 1) if i % 2 else img)
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={a.size}", "tmpfs", str(mnt)],
                      capture_output=True).returncode:
        print("bench_full_disk: cannot mount a tmpfs here (needs root); nothing measured")
        shutil.rmtree(work, ignore_errors=True)
        return
    try:
        n = ok = 0
        for free in (int(f) for f in a.free.split(",")):
            for kind, args in (("photos", [str(inp), *PHOTO]), ("video", VIDEO), ("video --no-overlay",
                                                                                 [*VIDEO, "--no-overlay"])):
                verdict, broken = _one(mnt, free, args)
                n += 1
                ok += not verdict.startswith("BAD") and not broken
                print(f"  {free:5d} KiB free, {kind:18s}: {verdict}; temporaries/unloadable files: {broken[:4]}")
        print(f"bench_full_disk: {ok} of {n} runs finished or stopped with one clear 'no space left' line "
              f"naming --out, with no temporary or unloadable file left")
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
