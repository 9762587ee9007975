"""Every case of the bad-input corpus (tests/reliability/bad_input_corpus.py) through the real CLI, in-process:
the declared outcome and exit code, no traceback, one error line naming the file, no partial
output, nothing written beside the inputs, and only finite numbers in what a success writes."""

import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from smplify.cli.main import COMMANDS, main
from bad_input_corpus import cases, points3d_cases

CASES = cases()
# The documented exit statuses (README "Exit codes"), written out: a changed status fails here.
EXIT = {"NoUsableKeypointsError": 3}


def test_the_corpus_is_large_and_covers_every_kind_of_input():
    kinds = {c.name.split("_")[0] for c in CASES}
    assert len(CASES) >= 50
    assert {"image", "openpose", "coco", "mmpose", "mpii", "csv", "npy", "model", "mask", "video", "scan"} <= kinds
    assert len({c.name for c in CASES}) == len(CASES)


@pytest.fixture
def raised(monkeypatch):
    """The exception each command's ``run`` raised (main() turns it into a line and a status)."""
    seen = []
    for mod, _ in COMMANDS.values():
        m = importlib.import_module(mod)
        real = m.run

        def run(args, _real=real):
            try:
                return _real(args)
            except BaseException as e:
                seen.append(e)
                raise
        monkeypatch.setattr(m, "run", run)
    return seen


def _numbers(x, where="result"):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _numbers(v, f"{where}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{where}[{i}]")
    elif isinstance(x, float):
        yield where, x


def _files(d: Path) -> set[Path]:
    return {p for p in d.rglob("*") if p.is_file()} if d.exists() else set()


def _check_success(out: Path, case) -> None:
    results = list(out.rglob("result.json"))
    assert results, f"{case.name}: no result.json under {out}"
    for r in results:
        data = json.loads(r.read_text())
        bad = [(w, v) for w, v in _numbers(data) if not math.isfinite(v)]
        assert not bad, f"{case.name}: non-finite values {bad[:3]}"
        if case.has_person is not None and "people" in data:
            assert bool(data["people"]) == case.has_person, case.name
    for z in out.rglob("*.npz"):
        with np.load(z) as f:
            for k in f.files:
                if f[k].dtype.kind == "f":
                    assert np.isfinite(f[k]).all(), f"{case.name}: {z.name}[{k}] not finite"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_case_lands_in_its_declared_class(case, tmp_path, capsys, raised, monkeypatch):
    monkeypatch.setenv("SMPLIFY_PWNED", str(tmp_path / "pwned"))
    inp = tmp_path / "in"
    inp.mkdir()
    argv = case.build(inp)
    inputs = _files(inp)
    out = tmp_path / "out"
    rc = main([*argv, "--out", str(out)])
    cap = capsys.readouterr()
    text = cap.out + cap.err
    assert "Traceback" not in text, text[-2000:]
    assert not (tmp_path / "pwned").exists(), "a pickle ran code"
    assert _files(inp) == inputs, "something was written beside the inputs"
    assert {p.parent for p in _files(tmp_path) - inputs} <= {q for p in _files(out) for q in [p.parent]}
    if case.expect is None:
        assert rc == 0, f"{case.name}: rc {rc}: {cap.err.strip()[-500:]}"
        _check_success(out, case)
        return
    err_lines = [ln for ln in cap.err.splitlines() if ln.startswith("smplify: error:")]
    want = EXIT.get(case.expect.__name__, 1)
    assert rc == want == case.expect.exit_code, f"{case.name}: rc {rc}, expected {want}: {cap.err[-500:]}"
    assert len(err_lines) == 1, cap.err
    assert case.names in err_lines[0] and case.says in err_lines[0], err_lines[0]
    errs = [e for e in raised if not isinstance(e, SystemExit)]
    if errs:  # the command raised it (a video's own failure is reported by its runner instead)
        assert isinstance(errs[-1], case.expect), f"{case.name}: {type(errs[-1]).__name__}: {errs[-1]}"
    assert not [p for p in _files(out) if p.name in ("result.json", "result.npz", "summary.json")], \
        f"{case.name}: partial output {sorted(map(str, _files(out)))[:5]}"


@pytest.mark.parametrize("case", points3d_cases(), ids=lambda c: c[0])
def test_a_bad_3d_keypoint_file_raises_one_error_naming_it(tmp_path, case):
    from smplify.detectors.keypoints3d_file import read_keypoints3d
    from smplify.errors import SmplifyError

    name, file_name, data, expect = case
    (tmp_path / file_name).write_bytes(data)
    with pytest.raises(SmplifyError) as info:
        read_keypoints3d(tmp_path / file_name, layout="h36m17")
    assert type(info.value) is expect, info.value
    assert file_name in str(info.value) and "\n" not in str(info.value)
