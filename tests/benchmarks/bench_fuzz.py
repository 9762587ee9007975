"""Fuzz every annotation reader and the restricted unpickler: any exception that is not a
:class:`smplify.errors.SmplifyError`, a hang, or a non-finite number in what a reader returns is a
finding.

The fuzzer is atheris (coverage-guided, libFuzzer); each reader runs in its own child process for
``--seconds``, starting from a valid seed file. Half of the inputs are the raw mutated bytes; the
other half are structure-aware: the seed's JSON tree with nodes replaced (by numbers such as NaN or
1e308, strings, nulls, lists, objects) or deleted, chosen by the fuzzer's bytes, so type confusion
deep inside a valid file is reached too. Findings are recorded (not raised), so one run lists them
all, grouped by exception type and the line that raised it.

    python tests/benchmarks/bench_fuzz.py                    # 30 s per reader
    python tests/benchmarks/bench_fuzz.py --seconds 5 --readers coco openpose
    python tests/benchmarks/bench_fuzz.py --replay DIR      # rerun the inputs a run saved
"""

from __future__ import annotations

import argparse
import io
import json
import os
import pickle
import re
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
COCO17 = [[320, 80], [330, 70], [310, 70], [340, 75], [300, 75], [360, 120], [280, 120], [380, 180], [260, 180],
          [390, 240], [250, 240], [345, 250], [295, 250], [350, 330], [290, 330], [355, 410], [285, 410]]
H36M17 = [[0.0, 0.1 * j, 3.0] for j in range(17)]


def _seed_json(name: str):
    """A valid document for the JSON readers."""
    flat = [v for x, y in COCO17 for v in (x, y, 0.9)]
    if name == "openpose":
        return {"version": 1.3, "people": [{"person_id": [-1], "pose_keypoints_2d": flat + [0.0] * 24,
                                            "hand_left_keypoints_2d": [], "face_keypoints_2d": []}]}
    if name == "coco":
        return {"images": [{"id": 1, "file_name": "good.jpg", "width": 640, "height": 480}],
                "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "keypoints": [
                    v for x, y in COCO17 for v in (x, y, 2)], "num_keypoints": 17, "bbox": [250, 70, 140, 340]}],
                "categories": [{"id": 1, "name": "person", "keypoints": ["nose"] * 17}]}
    if name == "mmpose":
        return {"meta_info": {"dataset_name": "coco"}, "instance_info": [{"frame_id": 1, "instances": [
            {"keypoints": COCO17, "keypoint_scores": [0.9] * 17, "bbox": [[240, 60, 400, 420]], "bbox_score": 0.9}]}]}
    if name == "mpii":
        return [{"image": "good.jpg", "joints": COCO17[:16], "joints_vis": [1] * 16, "center": [320, 240],
                 "scale": 2.0}]
    if name == "kp3d_json":
        return {"format": "smplify-keypoints3d", "layout": "h36m17", "frame": "camera", "units": "m",
                "images": {"good.jpg": [{"xyz": H36M17, "conf": [1.0] * 17, "bbox": [0, 0, 10, 10]}]}}
    raise KeyError(name)


def _seed_bytes(name: str) -> bytes:
    if name in ("openpose", "coco", "mmpose", "mpii", "kp3d_json"):
        return json.dumps(_seed_json(name)).encode()
    rows = np.c_[np.array(COCO17, float), np.full(17, 0.9)]
    if name == "csv":
        return ("\n".join(",".join(f"{v:.2f}" for v in r) for r in rows) + "\n").encode()
    buf = io.BytesIO()
    if name == "npy":
        np.save(buf, rows[None].astype(np.float32))
    elif name == "kp3d_npy":
        np.save(buf, np.c_[np.array(H36M17), np.ones(17)][None].astype(np.float32))
    elif name == "mask":
        from PIL import Image
        m = np.zeros((48, 64), np.uint8)
        m[10:40, 20:44] = 1
        Image.fromarray(m).save(buf, format="PNG")
    elif name == "pickle":
        import scipy.sparse as sp
        pickle.dump({"v_template": np.zeros((6, 3)), "f": np.array([[0, 1, 2]], np.uint32),
                     "J_regressor": sp.csc_matrix(np.eye(3, 6)), "kintree_table": np.array([[-1, 0], [0, 1]])},
                    buf, protocol=2)
    return buf.getvalue()


SUFFIX = {"openpose": ".json", "coco": ".json", "mmpose": ".json", "mpii": ".json", "kp3d_json": ".json",
          "csv": ".csv", "npy": ".npy", "kp3d_npy": ".npy", "mask": ".png", "pickle": ".pkl"}
READERS = list(SUFFIX)


def _finite(people) -> None:
    """Raise FloatingPointError when a returned person holds a non-finite number."""
    for p in people:
        for attr in ("xy", "conf", "xyz"):
            v = getattr(p, attr, None)
            if v is not None and not np.isfinite(np.asarray(v, float)).all():
                raise FloatingPointError(f"non-finite {attr} in a returned person")


def run_reader(name: str, path: Path) -> None:
    """Read ``path`` with reader ``name`` as the CLI would, and check what it returns."""
    from smplify.detectors.array_keypoints import ArrayKeypointsReader
    from smplify.detectors.coco_json import CocoJsonReader
    from smplify.detectors.keypoints3d_file import read_keypoints3d
    from smplify.detectors.mmpose_json import MMPoseJsonReader
    from smplify.detectors.mpii_json import MpiiJsonReader
    from smplify.detectors.openpose_json import read_openpose_json
    from smplify.detectors.user_masks import read_user_masks
    from smplify.body.smpl_pickle import load_restricted_pickle, to_array
    from smplify.keypoints import Keypoints2D

    img = "/x/good.jpg"
    if name == "openpose":
        _finite(read_openpose_json(path))
    elif name == "coco":
        _finite(CocoJsonReader(path).detect(image_path=img))
    elif name == "mmpose":
        r = MMPoseJsonReader(path)
        _finite(r.detect(image_path="/x/frame_000001.jpg"))
    elif name == "mpii":
        _finite(MpiiJsonReader(path).detect(image_path=img))
    elif name in ("csv", "npy"):
        _finite(ArrayKeypointsReader(path, layout="coco17", kind=name).detect(image_path=img))
    elif name in ("kp3d_json", "kp3d_npy"):
        f = read_keypoints3d(path, layout="h36m17")
        for key in list(f.by_key)[:4] or [None]:
            _finite([e.points for e in f.for_image(key, 0)])
    elif name == "mask":
        person = Keypoints2D("coco17", np.array(COCO17, np.float32) / 10, np.ones(17, np.float32))
        read_user_masks(path, "/x/m.jpg", (48, 64), [person])
    elif name == "pickle":
        data = load_restricted_pickle(path)
        if isinstance(data, dict):
            for v in list(data.values())[:8]:
                try:
                    to_array(v)
                except (TypeError, ValueError):
                    pass  # the model reader turns these into ModelFileError naming the key


# --- structure-aware mutation ---------------------------------------------------------------

_ODD = [float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 0, -1, 2 ** 63, 1e-320, "", "x", None, True,
        [], {}, [None], [[1, 2]], {"a": 1}, "nan", -0.0, 17, 2 ** 31]


def _nodes(doc, path=()):
    yield path
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _nodes(v, path + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _nodes(v, path + (i,))


def _mutate(doc, fdp):
    """``doc`` with 1-4 nodes replaced or deleted, each choice taken from the fuzzer's bytes."""
    for _ in range(fdp.ConsumeIntInRange(1, 4)):
        paths = list(_nodes(doc))
        where = paths[fdp.ConsumeIntInRange(0, len(paths) - 1)]
        op = fdp.ConsumeIntInRange(0, 3)
        val = _ODD[fdp.ConsumeIntInRange(0, len(_ODD) - 1)] if op < 3 else fdp.ConsumeUnicodeNoSurrogates(8)
        val = json.loads(json.dumps(val))  # a fresh copy: a shared list must not end up inside itself
        if not where:
            doc = val if op != 0 else [doc]
            continue
        parent = doc
        for k in where[:-1]:
            parent = parent[k]
        if op == 0 and isinstance(parent, (dict, list)) and len(parent):
            del parent[where[-1]]
        else:
            parent[where[-1]] = val
    return doc


# --- child: one reader under atheris --------------------------------------------------------

def _child(name: str, seconds: int, work: Path) -> None:
    import atheris

    with atheris.instrument_imports(include=["detectors", "smplify"]):
        import smplify.detectors.array_keypoints, detectors.coco_json, detectors.keypoints3d_file  # noqa: F401,E401
        import smplify.detectors.mmpose_json, detectors.mpii_json, detectors.openpose_json  # noqa: F401,E401
        import smplify.detectors.user_masks, smplify.body.smpl_pickle, smplify.keypoints  # noqa: F401,E401
    from smplify.errors import SmplifyError

    import logging
    logging.disable(logging.CRITICAL)
    target = work / f"input{SUFFIX[name]}"
    seed_json = _seed_json(name) if SUFFIX[name] == ".json" else None
    findings = work / "findings.jsonl"
    seen: set = set()

    def one(data: bytes) -> None:
        if seed_json is not None and data[:1] and data[0] & 1:
            fdp = atheris.FuzzedDataProvider(data[1:])
            doc = _mutate(json.loads(json.dumps(seed_json)), fdp)
            data = json.dumps(doc).encode()
        target.write_bytes(data)
        try:
            run_reader(name, target)
        except SmplifyError as e:
            if str(target) not in str(e) and target.name not in str(e):
                _record(FileNotFoundError(f"message does not name the file: {e}"), data)
        except Exception as e:  # noqa: BLE001 -- every other exception is the finding
            _record(e, data)

    def _record(e: BaseException, data: bytes) -> None:
        tb = traceback.extract_tb(e.__traceback__)
        own = [f for f in tb if "/detectors/" in f.filename or "/smplify/" in f.filename] or tb or [None]
        where = f"{Path(own[-1].filename).name}:{own[-1].lineno}" if own[-1] else "?"
        key = (type(e).__name__, where)
        if key in seen:
            return
        seen.add(key)
        (work / f"crash_{len(seen)}{SUFFIX[name]}").write_bytes(data)
        with findings.open("a") as fh:
            fh.write(json.dumps({"type": key[0], "where": where, "msg": str(e)[:200]}) + "\n")

    corpus = work / "corpus"
    corpus.mkdir(exist_ok=True)
    (corpus / "seed").write_bytes(_seed_bytes(name))
    if seed_json is not None:
        (corpus / "seed_tree").write_bytes(b"\x01" + os.urandom(64))
    atheris.Setup([sys.argv[0], f"-max_total_time={seconds}", "-timeout=10", "-rss_limit_mb=4096",
                   "-max_len=4096", f"-artifact_prefix={work}/", str(corpus)], one)
    atheris.Fuzz()


def _parent(names: list[str], seconds: int, keep: Path | None) -> int:
    print(f"fuzzing {len(names)} readers, {seconds} s each (atheris {_atheris_version()})")
    total = 0
    for name in names:
        work = Path(tempfile.mkdtemp(prefix=f"fuzz_{name}_", dir=keep))
        r = subprocess.run([sys.executable, __file__, "--child", name, "--seconds", str(seconds), "--work", str(work)],
                           capture_output=True, text=True, cwd=ROOT, timeout=seconds + 120)
        (work / "stderr.txt").write_text(r.stderr)
        m = re.search(r"Done (\d+) runs in (\d+) second", r.stderr)
        execs = int(m.group(1)) if m else -1
        found = [json.loads(ln) for ln in (work / "findings.jsonl").read_text().splitlines()] \
            if (work / "findings.jsonl").exists() else []
        if r.returncode != 0 and not m:
            kind = "hang" if "timeout" in r.stderr.lower() else f"abort rc={r.returncode}"
            found.append({"type": kind, "where": "-", "msg": r.stderr.strip().splitlines()[-1][:200]})
        total += len(found)
        print(f"  {name:10s} {execs:8d} executions  {execs / max(seconds, 1):7.0f}/s  {len(found)} findings  ({work})")
        for f in found:
            print(f"      {f['type']} at {f['where']}: {f['msg']}")
    print(f"total findings: {total}")
    return 1 if total else 0


def _atheris_version() -> str:
    import importlib.metadata
    return importlib.metadata.version("atheris")


def _replay(folder: Path) -> int:
    """Rerun the saved crash inputs of a run (the readers' fixes make these SmplifyErrors)."""
    from smplify.errors import SmplifyError
    bad = 0
    for f in sorted(folder.glob("fuzz_*/crash_*")):
        name = f.parent.name.split("_", 1)[1].rsplit("_", 1)[0]
        try:
            run_reader(name, f)
            print(f"ok     {f}")
        except SmplifyError as e:
            print(f"error  {f}: {str(e)[:120]}")
        except Exception as e:  # noqa: BLE001
            bad += 1
            print(f"CRASH  {f}: {type(e).__name__}: {e}")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=int, default=30)
    ap.add_argument("--readers", nargs="+", default=READERS, choices=READERS)
    ap.add_argument("--keep", type=Path, help="a folder for each reader's work dir (crash inputs, findings)")
    ap.add_argument("--replay", type=Path, help="rerun the crash inputs saved under this folder")
    ap.add_argument("--child")
    ap.add_argument("--work", type=Path)
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    if a.child:
        _child(a.child, a.seconds, a.work)
        return 0
    if a.replay:
        return _replay(a.replay)
    if a.keep:
        a.keep.mkdir(parents=True, exist_ok=True)
    return _parent(a.readers, a.seconds, a.keep)


if __name__ == "__main__":
    sys.exit(main())
