"""Whole ``smplify`` processes as a user runs them: a photo, start-up, threads under load, a folder, a video.

Every figure is the wall time of fresh processes with warm caches (the anny cache built, the OS
file cache filled by a first untimed run). This host's speed swings within minutes and it is
shared, so the runs of each comparison are interleaved and the report leans on ratios within one
run; the load average (``uptime``) is printed with every figure.

    python tests/benchmarks/bench_cli.py [--base REV] [--repeats 5] [--only skier,startup,threads,folder,video]

- **skier**: ``smplify samples/skier.jpg --out DIR`` (default outputs), median wall time, with the
  split this checkout prints with ``--timings`` (start-up, detect, fit, write, render); with
  ``--base`` the other revision's processes are interleaved with this checkout's.
- **startup**: the time before the first fit (interpreter, imports, model and detector set-up)
  beyond what ``python -c "import torch"`` takes (its import, not the interpreter's teardown of
  torch afterwards, which the smplify script skips), both timed interleaved.
- **threads**: the skier with one CPU-bound process beside it, the default settings against
  ``--threads 1``, ``2`` and ``0`` (torch's own), interleaved; the default's time over the best's.
- **folder**: a folder of at least 24 photos (the skier, and the shared COCO and MPII photos if
  ``../shared`` is there, each also mirrored and at 0.8 scale) with ``--no-render``: photos/s
  batched (the default) against one by one (``--batch 1``), and against ``--base``.
- **video**: ``smplify samples/pose2sim_single_person.mp4`` with its overlay video, frames/s
  from decode to ``overlay.mp4``, and the fitting's own frames/s from ``summary.json``.

The other revision runs from a ``git worktree`` checkout (its ``detectors/`` and ``priors/``
linked in as ``smplify.detectors`` / ``smplify.priors``, as the install maps them).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data"
SKIER = ROOT / "samples" / "skier.jpg"
VIDEO = ROOT / "samples" / "pose2sim_single_person.mp4"
_LAUNCH = ("import sys; sys.path.insert(0, {root!r}); import smplify.cli.main as m; "
           "(m.console if hasattr(m, 'console') else lambda: sys.exit(m.main()))()")


def load() -> str:
    """The 1-minute load average, as ``uptime`` prints it."""
    return f"load {os.getloadavg()[0]:.2f}"


def checkout(rev: str, tmp: Path) -> Path:
    """``rev`` in a worktree under ``tmp``, importable as ``smplify`` from its root."""
    tree = tmp / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(tree), rev],
                   check=True, capture_output=True)
    for part in ("detectors", "priors"):
        (tree / "smplify" / part).symlink_to(tree / part, target_is_directory=True)
    return tree


def smplify_cmd(root: Path) -> list[str]:
    return [sys.executable, "-c", _LAUNCH.format(root=str(root))]


def run(cmd: list[str], env: dict | None = None) -> tuple[float, str]:
    """Wall seconds and stderr of one process (raises when it fails); the stderr gets a last line
    ``spawned at T`` (this process's time.perf_counter, the same monotonic clock as the child's)
    and ``cpu S`` (the child's user + system CPU seconds)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[-6:])} failed ({p.returncode}): {p.stderr.strip()[-400:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return dt, p.stderr + f"\nspawned at {t0:.3f}\ncpu {cpu:.3f}"


def cpu_s(stderr: str) -> float:
    """The ``cpu S`` line that :func:`run` appends."""
    return float(re.findall(r"\ncpu ([0-9.]+)", stderr)[-1])


def split(stderr: str) -> dict[str, float]:
    """The ``--timings`` line: {start-up, detect, fit, write, render, total}, plus ``before-main``
    (interpreter start and imports until ``main()``: the child's clock at main() minus the spawn)."""
    m = re.search(r"timings: (.*)", stderr)
    if not m:
        return {}
    out = {k: float(v) for k, v in re.findall(r"([a-z-]+) ([0-9.]+) s", m.group(1))}
    t_main = re.search(r"from main\(\) at ([0-9.]+) s", m.group(1))
    spawned = re.search(r"spawned at ([0-9.]+)", stderr)
    if t_main and spawned:
        out["before-main"] = float(t_main.group(1)) - float(spawned.group(1))
    return out


def med(xs) -> float:
    return statistics.median(xs) if xs else float("nan")


def interleave(cmds: dict[str, list[str]], repeats: int, env: dict | None = None) -> dict[str, list[tuple]]:
    """Each command ``repeats`` times, the order rotated every round; ``{name: [(wall, stderr)]}``."""
    names = list(cmds)
    out: dict[str, list[tuple]] = {n: [] for n in names}
    for r in range(repeats):
        for n in names[r % len(names):] + names[: r % len(names)]:
            out[n].append(run(cmds[n], env))
    return out


def bench_skier(this: list[str], base: list[str] | None, repeats: int, tmp: Path) -> None:
    cmds = {"this": [*this, str(SKIER), "--out", str(tmp / "sk_this"), "--timings"]}
    if base:
        cmds["base"] = [*base, str(SKIER), "--out", str(tmp / "sk_base")]
    for c in cmds.values():
        run(c)  # warm the file cache
    res = interleave(cmds, repeats)
    parts = [split(e) for _, e in res["this"]]
    walls = [w for w, _ in res["this"]]
    keys = ("before-main", "start-up", "detect", "fit", "write", "render")
    line = ", ".join(f"{k} {med([p.get(k, 0) for p in parts]):.2f}" for k in keys)
    ends = med([w - p["before-main"] - p["total"] for (w, _), p in zip(res["this"], parts)])
    print(f"skier, default outputs ({load()}): this {med(walls):.2f} s wall (median of {repeats}); "
          f"split (s): {line} (start-up: main() to the first fit; detect runs beside it), "
          f"exit {ends:.2f}")
    if base:
        b = [w for w, _ in res["base"]]
        ratio = med([t / s for t, s in zip(walls, b)])
        print(f"  base {med(b):.2f} s wall; this / base x{ratio:.2f} (median of the pairs)")


def bench_startup(this: list[str], repeats: int, tmp: Path) -> None:
    # the import alone: python's teardown of torch (about as long again) is no part of a start-up
    cmds = {"torch": [sys.executable, "-c", "import os, torch; os._exit(0)"],
            "this": [*this, str(SKIER), "--out", str(tmp / "st_this"), "--timings", "--no-render"]}
    res = interleave(cmds, repeats)
    torch_s = med([w for w, _ in res["torch"]])
    first_fit = []
    for w, e in res["this"]:
        p = split(e)
        first_fit.append(p["before-main"] + p["start-up"])  # process start -> the first fit
    print(f"start-up before the first fit ({load()}): {med(first_fit):.2f} s; python -c 'import torch' "
          f"{torch_s:.2f} s (without its teardown); beyond it {med(first_fit) - torch_s:.2f} s")


def _busy() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def bench_threads(this: list[str], repeats: int, tmp: Path) -> None:
    base = [*this, str(SKIER), "--out", str(tmp / "th"), "--no-render"]
    cmds = {"default": base, "--threads 1": [*base, "--threads", "1"], "--threads 2": [*base, "--threads", "2"],
            "--threads 0": [*base, "--threads", "0"]}
    busy = _busy()
    try:
        time.sleep(1.0)
        res = interleave(cmds, repeats)
    finally:
        busy.kill()
        busy.wait()
    meds = {n: med([w for w, _ in r]) for n, r in res.items()}
    best = min(meds, key=meds.get)
    print(f"threads, one CPU-bound process beside ({load()}): "
          + ", ".join(f"{n} {t:.2f} s" for n, t in meds.items())
          + f"; default / best ({best}) x{meds['default'] / meds[best]:.2f}")


def photo_folder(tmp: Path) -> Path:
    """>= 24 photos: the skier and the shared COCO/MPII photos, each also mirrored and at 0.8 scale."""
    import cv2

    src = [SKIER] + sorted((SHARED / "images" / "coco").glob("*.jpg")) + sorted((SHARED / "images" / "mpii").glob("*.jpg"))
    d = tmp / "photos"
    d.mkdir(exist_ok=True)
    for p in src:
        img = cv2.imread(str(p))
        cv2.imwrite(str(d / f"{p.stem}.jpg"), img)
        cv2.imwrite(str(d / f"{p.stem}_mirror.jpg"), cv2.flip(img, 1))
        cv2.imwrite(str(d / f"{p.stem}_small.jpg"), cv2.resize(img, None, fx=0.8, fy=0.8))
    while len(list(d.glob("*.jpg"))) < 24:  # without ../shared: the skier at more scales
        k = len(list(d.glob("*.jpg")))
        img = cv2.imread(str(SKIER))
        cv2.imwrite(str(d / f"skier_{k}.jpg"), cv2.resize(img, None, fx=0.6 + 0.05 * k, fy=0.6 + 0.05 * k))
    return d


def bench_folder(this: list[str], base: list[str] | None, repeats: int, tmp: Path) -> None:
    d = photo_folder(tmp)
    n = len(list(d.glob("*.jpg")))
    common = ["--no-render", "--mesh-format", "obj,glb"]
    cmds = {"batched": [*this, str(d), "--out", str(tmp / "f_b"), *common],
            "one by one": [*this, str(d), "--out", str(tmp / "f_1"), "--batch", "1", *common]}
    if base:
        cmds["base"] = [*base, str(d), "--out", str(tmp / "f_base"), *common]
    res = interleave(cmds, repeats)
    rate = {k: n / med([w for w, _ in r]) for k, r in res.items()}
    cpu = {k: med([cpu_s(e) for _, e in r]) / n for k, r in res.items()}
    print(f"folder of {n} photos, --no-render ({load()}): " + ", ".join(f"{k} {v:.2f} photos/s" for k, v in rate.items())
          + " (CPU-s a photo: " + ", ".join(f"{k} {v:.2f}" for k, v in cpu.items()) + ")"
          + f"; batched / one by one x{rate['batched'] / rate['one by one']:.2f}"
          + (f", batched / base x{rate['batched'] / rate['base']:.2f}" if base else ""))


def bench_video(this: list[str], base: list[str] | None, repeats: int, tmp: Path, end: int | None) -> None:
    extra = ["--end", str(end)] if end else []
    cmds = {"this": [*this, str(VIDEO), "--out", str(tmp / "v_this"), *extra]}
    if base:
        cmds["base"] = [*base, str(VIDEO), "--out", str(tmp / "v_base"), *extra]
    walls: dict[str, list[float]] = {k: [] for k in cmds}
    fit_fps: dict[str, list[float]] = {k: [] for k in cmds}
    for r in range(repeats):
        for k in (list(cmds) if r % 2 == 0 else list(cmds)[::-1]):
            shutil.rmtree(tmp / f"v_{k}", ignore_errors=True)  # a fresh run, not a resume
            w, _ = run(cmds[k])
            walls[k].append(w)
            summary = json.loads((tmp / f"v_{k}" / VIDEO.stem / "summary.json").read_text())
            fit_fps[k].append(summary.get("fit_fps") or float("nan"))
            frames = summary["frames"]
    for k in cmds:
        print(f"video {VIDEO.name}, {frames} frames, overlay.mp4 on ({load()}), {k}: "
              f"{frames / med(walls[k]):.2f} frames/s end to end (process wall), "
              f"fitting {med(fit_fps[k]):.2f} frames/s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default=None, help="a git revision to compare against (e.g. main)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", default="skier,startup,threads,folder,video")
    ap.add_argument("--video-end", type=int, default=None, help="fit the video's first N frames only")
    args = ap.parse_args(argv)
    this = smplify_cmd(ROOT)
    only = set(args.only.split(","))
    with tempfile.TemporaryDirectory(prefix="smplify_cli_") as d:
        tmp = Path(d)
        try:
            base = smplify_cmd(checkout(args.base, tmp)) if args.base else None
            if "skier" in only:
                bench_skier(this, base, args.repeats, tmp)
            if "startup" in only:
                bench_startup(this, args.repeats, tmp)
            if "threads" in only:
                bench_threads(this, args.repeats, tmp)
            if "folder" in only:
                bench_folder(this, base, max(1, args.repeats // 2), tmp)
            if "video" in only:
                bench_video(this, base, max(1, args.repeats // 2), tmp, args.video_end)
        finally:
            if args.base:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp / "tree")],
                               capture_output=True)
                subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
