"""Scan registration against exact truth (issue: fitting bodies to 3D scans).

Subjects (tests/register/synth_scans.py): anny posed from the pose corpus' held-out test split,
random shapes, clothing-like offsets (0-3 cm, a loose hem on some). Scan types: ``full`` (30k
points, 3 mm noise, 5 % holes), ``depth`` (640x480 depth PNG16 from a random side, with its
intrinsics), ``sparse`` (5k points, 3 mm noise). Each scan is written to a file and registered
through :func:`smplify.register_scan` as a user would call it, with the automatic landmarks and
SMPL+D detail, and again without landmarks (the facing figure without them). Printed per type:
v2v of the body fit to the true undressed body (mm), scan-to-fit without / with D (mm),
facing errors (fit's front more than 45 degrees from the truth's) with / without landmarks, and
seconds per scan with the host's load average (the host is shared: compare within one run).

``--inverter``: the full scans' hole-free dressed meshes (the truth's topology, so with
correspondences) also registered by ``anny.AnnyInverter``, v2v to the undressed truth.
``--sequence``: 30 frames of one test-split clip as sparse clouds, one shape: the sequence fit
(one shape + smoothness) against frame-by-frame tracking, at their surface errors.
``--base REV`` (with ``--cli``): subject 0's ``smplify register`` processes of each type
interleaved with those of revision ``REV`` (a git worktree, as ``bench_cli.py --base``),
``--repeats`` each: median CPU seconds, the split from ``result.json``'s timings, and how far
the two revisions' fits are apart (the same numbers out, or not).

    python tests/benchmarks/bench_register.py --n 4 --inverter --sequence
    python tests/benchmarks/bench_register.py --n 1 --cli --base main --repeats 3
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "register"))

import synth_scans as ss  # noqa: E402


def facing_error_deg(f_fit, f_true) -> float:
    a, b = np.array([f_fit[0], f_fit[2]]), np.array([f_true[0], f_true[2]])
    c = a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-9)
    return math.degrees(math.acos(float(np.clip(c, -1, 1))))


def write_scan(kind: str, s, rng, folder: Path, i: int):
    """The scan as a file, and register_scan's keyword arguments for it."""
    import cv2

    if kind == "depth":
        d = ss.depth_scan(s, rng)
        path = folder / f"s{i}_depth.png"
        cv2.imwrite(str(path), np.round(d["depth"] * 1000).astype(np.uint16))
        c = d["camera"]
        # registration frame = camera frame turned to +y up; the truth goes along
        kw = {"intrinsics": f"{c.fx},{c.fy},{c.cx},{c.cy}"}
        return path, kw, (d["R"], d["eye"])
    sc = ss.full_scan(s, rng) if kind == "full" else ss.sparse_scan(s, rng)
    path = folder / f"s{i}_{kind}.xyz"
    np.savetxt(path, np.hstack([sc["points"] * 1000.0, sc["normals"]]), fmt="%.4f")
    return path, {"up": "+y"}, None


def truth_in_scan_frame(s, cam, scan_rotation):
    """The truth's vertices and joints-facing in the registration frame of the scan file."""
    v = s.vertices
    if cam is not None:
        R, eye = cam
        v = (v - eye) @ R.T                     # world -> camera (OpenCV)
    return v @ scan_rotation.T


def cli_seconds(path, kw, out) -> tuple[float, float]:
    """(wall, CPU) seconds of one ``smplify register`` process on ``path`` as a user runs it."""
    import resource
    import subprocess

    flags = ["--detail", "offsets"] + [a for k, v in kw.items() for a in (f"--{k}", str(v))]
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "smplify.cli.main", "register", str(path), "--out", str(out), *flags],
                   check=True, capture_output=True)
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter() - t0, (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)


def cli_versus(path, kw, folder, base_root, repeats: int) -> None:
    """Subject 0's ``smplify register`` processes of this checkout and of ``base_root``,
    interleaved: CPU seconds (median), the wall split of ``result.json`` (``outside``: the
    process's wall time beyond ``total``: start-up, imports, files, report), the fits' gap."""
    import json
    import statistics

    import bench_cli as bc

    flags = ["--detail", "offsets"] + [a for k, v in kw.items() for a in (f"--{k}", str(v))]
    roots = {"this": bc.ROOT, "base": base_root}
    cmds = {n: [*bc.smplify_cmd(r), "register", str(path), "--out", str(folder / f"vs_{n}"), *flags]
            for n, r in roots.items()}
    cpu, split, loads = {n: [] for n in cmds}, {n: [] for n in cmds}, []
    for r in range(repeats):
        for n in list(cmds)[r % 2:] + list(cmds)[: r % 2]:
            wall, err = bc.run(cmds[n])
            cpu[n].append(bc.cpu_s(err))
            t = json.loads((folder / f"vs_{n}" / "result.json").read_text())["timings"]
            # outside register_scan's own clock: start-up, imports, files and report
            split[n].append({**t, "process": wall, "outside": wall - t["total"]})
            loads.append(os.getloadavg()[0])
    res = {n: json.loads((folder / f"vs_{n}" / "result.json").read_text()) for n in cmds}
    gap = max(float(np.abs(np.asarray(res["this"]["params"][k]) - np.asarray(res["base"]["params"][k])).max())
              for k in res["this"]["params"])
    for n in cmds:
        parts = {k: statistics.median(t[k] for t in split[n]) for k in split[n][0]}
        m = res[n]["metrics"]
        print(f"    {n}: CPU {statistics.median(cpu[n]):.2f} s (median of {repeats}: "
              f"{' / '.join(f'{c:.1f}' for c in cpu[n])}), wall split "
              + ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
              + f"; s2f {m['scan_to_fit']['mean']} / with D {m.get('scan_to_fit_detail', {}).get('mean')} mm", flush=True)
    print(f"    this / base CPU x{statistics.median(cpu['this']) / statistics.median(cpu['base']):.2f}; "
          f"largest parameter difference {gap:.2g}; load {min(loads):.1f}-{max(loads):.1f}", flush=True)


def bench_scans(body, n, seed, kinds, folder, cli=False, base_root=None, repeats=3, skip_fits=False):
    from smplify import register_scan
    from smplify.errors import SmplifyError
    from smplify.register.inputs import read_scan
    from smplify.register.pipeline import body_facing

    subjects, rng = ss.test_subjects(body, n, seed)
    rows = {k: [] for k in kinds}
    for i, s in enumerate(subjects):
        for kind in kinds:
            path, kw, cam = write_scan(kind, s, rng, folder, i)
            scan = read_scan(path, **kw)
            vt = truth_in_scan_frame(s, cam, scan.rotation)
            jt = body(torch.tensor(s.pose)[None].float(), torch.tensor(s.shape)[None].float(),
                      torch.tensor(s.global_orient)[None].float(), torch.tensor(s.transl)[None].float()).joints[0]
            jt = truth_in_scan_frame(type("S", (), {"vertices": jt.detach().double().numpy()})(), cam, scan.rotation)
            ft = body_facing(body, jt)
            if skip_fits:
                if i == 0 and cli and base_root is not None:
                    print(f"  {kind:6s} subject {i}: smplify register processes, this checkout against the base")
                    cli_versus(path, kw, folder, base_root, repeats)
                continue
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                r = register_scan(path, detail="offsets", report=False, **kw)
            except SmplifyError as e:   # a failed registration counts, with its reason
                print(f"  {kind:6s} subject {i}: FAILED ({type(e).__name__}: {str(e)[:90]})", flush=True)
                rows[kind].append(None)
                continue
            dt, cpu = time.perf_counter() - t0, time.process_time() - c0
            try:
                r0 = register_scan(path, landmarks="off", report=False, **kw)
            except SmplifyError:
                r0 = None
            v2v = float(np.linalg.norm(r.vertices - vt, axis=1).mean() * 1000)
            rows[kind].append({"v2v": v2v, "s2f": r.metrics["scan_to_fit"]["mean"],
                               "s2fD": r.metrics["scan_to_fit_detail"]["mean"],
                               "face": facing_error_deg(r.facing, ft),
                               "face0": facing_error_deg(r0.facing, ft) if r0 else 180.0,
                               "v2v0": float(np.linalg.norm(r0.vertices - vt, axis=1).mean() * 1000) if r0 else np.nan,
                               "t": dt, "cpu": cpu, "load": os.getloadavg()[0], "lm": r.landmarks is not None})
            x = rows[kind][-1]
            print(f"  {kind:6s} subject {i}: v2v {x['v2v']:.1f} mm (no landmarks {x['v2v0']:.1f}), scan-to-fit "
                  f"{x['s2f']:.1f} / with D {x['s2fD']:.1f} mm, facing {x['face']:.0f} deg (no landmarks "
                  f"{x['face0']:.0f}), {dt:.1f} s ({cpu:.1f} s CPU) at load {x['load']:.1f}", flush=True)
            if i == 0 and cli and base_root is not None:
                print(f"  {kind:6s} subject {i}: smplify register processes, this checkout against the base", flush=True)
                cli_versus(path, kw, folder, base_root, repeats)
            elif i == 0 and cli:
                x["cli"] = cli_seconds(path, kw, folder / f"out_{kind}")
                print(f"  {kind:6s} subject {i}: smplify register process {x['cli'][0]:.1f} s wall, "
                      f"{x['cli'][1]:.1f} s CPU (imports, landmarks, fit, detail, files, report)", flush=True)
    return rows


def summarise(rows):
    print("\ntype    n fail  v2v mm (median)  v2v no-lm  s2f mm  s2f+D mm  facing err lm / no-lm  s/scan (CPU)  load")
    print("(failed registrations: NotAPersonError raised; a failed run without landmarks counts as a facing error)")
    for kind, rs_all in rows.items():
        rs = [r for r in rs_all if r is not None]
        fails = len(rs_all) - len(rs)
        if not rs:
            print(f"{kind:6s} {len(rs_all):2d} {fails:4d}")
            continue
        a = {k: np.array([r[k] for r in rs]) for k in rs[0] if k != "cli"}
        print(f"{kind:6s} {len(rs_all):2d} {fails:4d}  {a['v2v'].mean():6.1f} ({np.median(a['v2v']):5.1f})   {np.nanmean(a['v2v0']):7.1f}  "
              f"{a['s2f'].mean():6.1f}  {a['s2fD'].mean():7.1f}    {100 * (a['face'] > 45).mean():4.0f} % / "
              f"{100 * (a['face0'] > 45).mean():3.0f} %        {a['t'].mean():5.1f} ({a['cpu'].mean():4.1f})  {a['load'].mean():4.1f}")


def bench_inverter(body, n, seed):
    """anny.AnnyInverter on the hole-free dressed meshes (anny's frame, same topology)."""
    from smplify.body import anny_cache as ac

    _, model = ac._load_anny(verbose=False)
    model = model.to(torch.float32)      # the inverter builds float32 tensors (torch.eye) into the pose
    inv = __import__("anny").AnnyInverter(model)
    R = ac.ANNY_TO_MODEL
    subjects, _ = ss.test_subjects(body, n, seed)
    errs, times = [], []
    for s in subjects:
        target = torch.tensor(s.dressed @ R, dtype=torch.float32)[None]     # model frame -> anny's
        t0 = time.perf_counter()
        _, _, v_hat = inv(target)
        times.append(time.perf_counter() - t0)
        v = v_hat[0].detach().double().numpy() @ R.T
        errs.append(float(np.linalg.norm(v - s.vertices, axis=1).mean() * 1000))
        print(f"  AnnyInverter: v2v {errs[-1]:.1f} mm ({times[-1]:.1f} s)", flush=True)
    print(f"AnnyInverter on {n} hole-free dressed meshes: v2v {np.mean(errs):.1f} mm, {np.mean(times):.1f} s each")


def bench_sequence(body, seed, frames=30):
    from smplify.priors.corpus import load_corpus
    from smplify.register import RegisterConfig
    from smplify.register.inputs import scan_from_arrays
    from smplify.register.metrics import scan_to_fit_mm
    from smplify.register.sequence import register_sequence

    poses, orients = load_corpus("test", "anny", with_global=True)
    clip = np.load(Path(ss.__file__).resolve().parents[2] / "priors/data/corpus_anny_v1.npz")["clip"]
    test_rows = np.isin(clip, np.flatnonzero(np.load(Path(ss.__file__).resolve().parents[2]
                                                      / "priors/data/corpus_anny_v1.npz")["clip_split"] == "test"))
    c = clip[test_rows]
    start = int(np.flatnonzero((c[:-frames] == c[frames:]))[len(c) // 3])
    rng = np.random.default_rng(seed)
    shape = torch.tensor(ss.random_shape(body, rng))[None].float()
    scans, truth = [], []
    for t in range(frames):
        p = {"pose": torch.tensor(poses[start + t])[None], "shape": shape,
             "global_orient": torch.tensor(orients[start + t])[None], "transl": torch.zeros(1, 3)}
        with torch.no_grad():
            v = body(**p, vertices=True).vertices[0].double().numpy()
        s = ss.Subject(poses[start + t], shape[0].numpy(), orients[start + t], np.zeros(3), v, v, body.faces.numpy(), False)
        sc = ss.sparse_scan(s, rng)
        scans.append(scan_from_arrays(sc["points"], units="m", up="+y"))
        truth.append(v)
    truth = np.stack(truth)
    cfg = RegisterConfig()
    for smooth in (False, True):
        t0 = time.perf_counter()
        r = register_sequence(scans, config=cfg, smooth=smooth)
        dt = time.perf_counter() - t0
        acc = np.linalg.norm(r.vertices[2:] - 2 * r.vertices[1:-1] + r.vertices[:-2], axis=-1).mean() * 1000
        acc_t = np.linalg.norm(truth[2:] - 2 * truth[1:-1] + truth[:-2], axis=-1).mean() * 1000
        s2f = np.mean([scan_to_fit_mm(sc.points, v, body.faces.numpy()).mean() for sc, v in zip(scans, r.vertices)])
        v2v = np.linalg.norm(r.vertices - truth, axis=-1).mean() * 1000
        print(f"sequence {'one shape + smoothness' if smooth else 'frame by frame       '}: acceleration "
              f"{acc:.2f} mm/frame^2 (truth {acc_t:.2f}), scan-to-fit {s2f:.1f} mm, v2v {v2v:.1f} mm, "
              f"{dt:.0f} s for {frames} frames", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4, help="subjects per scan type")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--types", default="full,depth,sparse")
    ap.add_argument("--inverter", action="store_true")
    ap.add_argument("--sequence", action="store_true")
    ap.add_argument("--cli", action="store_true", help="also time one smplify register process per scan type")
    ap.add_argument("--base", default=None, help="with --cli: a git revision whose processes are interleaved")
    ap.add_argument("--repeats", type=int, default=3, help="with --base: processes of each revision per type")
    ap.add_argument("--skip-fits", action="store_true", help="with --base: only the processes, no in-process fits")
    args = ap.parse_args()
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    from smplify.body import load_body_model

    body = load_body_model("anny")
    print(f"bench_register: n={args.n} seed={args.seed} {time.strftime('%Y-%m-%d')}, "
          f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    kinds = [k for k in args.types.split(",") if k]
    with tempfile.TemporaryDirectory() as tmp:
        base_root = None
        if args.base:
            import bench_cli as bc

            base_root = bc.checkout(args.base, Path(tmp))
        try:
            if kinds:
                summarise(bench_scans(body, args.n, args.seed, kinds, Path(tmp), args.cli, base_root, args.repeats,
                                      args.skip_fits))
        finally:
            if base_root is not None:
                import subprocess

                subprocess.run(["git", "-C", str(Path(__file__).resolve().parents[2]), "worktree", "remove",
                                "--force", str(base_root)], capture_output=True)
                subprocess.run(["git", "-C", str(Path(__file__).resolve().parents[2]), "worktree", "prune"],
                               capture_output=True)
    if args.inverter:
        bench_inverter(body, args.n, args.seed)
    if args.sequence:
        bench_sequence(body, args.seed)


if __name__ == "__main__":
    main()
