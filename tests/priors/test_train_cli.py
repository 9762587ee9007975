"""``python -m smplify.priors``: subcommand dispatch and the training-step registry."""

from __future__ import annotations

import subprocess
import sys

import pytest

from smplify.errors import ConfigError
from smplify.priors import train


def _run(*args):
    return subprocess.run([sys.executable, "-m", "smplify.priors", *args], capture_output=True,
                          text=True, timeout=120)


def test_cli_lists_steps_and_rejects_unknown():
    r = _run("train", "--list")
    assert r.returncode == 0 and "corpus:" in r.stdout and "gmm:" in r.stdout and "vae:" in r.stdout
    r = _run("train", "no_such_step", "--out-dir", "/tmp/never_written")
    assert r.returncode == 1 and "no_such_step" in r.stderr
    assert _run("frobnicate").returncode == 2
    assert _run("--help").returncode == 0


def test_register_step_runs_in_order(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(train, "STEPS", {"a": lambda ctx: calls.append("a") or {"x": 1}})
    monkeypatch.setattr(train, "_EXTRA", {})
    train.register_step("b", lambda ctx: calls.append("b") or {})
    ctx = train.TrainContext(mocap_dir=tmp_path, out_dir=tmp_path / "out")
    res = train.run_steps(None, ctx)
    assert calls == ["a", "b"] and res["a"]["x"] == 1 and "seconds" in res["b"]
    assert train.run_steps(["b"], ctx) and calls[-1] == "b"
    with pytest.raises(ConfigError, match="zzz"):
        train.run_steps(["zzz"], ctx)


def test_gmm_step_takes_its_component_count_from_the_context(tmp_path, monkeypatch):
    import smplify.priors.gmm as gmm

    seen = []
    monkeypatch.setattr(gmm, "train_gmm", lambda ctx, *, k=16, untwisted=(), twist_sd_scale=1.0:
                        seen.append((k, untwisted, twist_sd_scale)) or {})
    train.step_gmm(train.TrainContext(mocap_dir=tmp_path, out_dir=tmp_path, gmm_components=12))
    train.step_gmm(train.TrainContext(mocap_dir=tmp_path, out_dir=tmp_path,
                                      gmm_untwisted=("LeftArm",), gmm_twist_sd_scale=2.0))
    assert seen == [(12, (), 1.0), (16, ("LeftArm",), 2.0)]
    r = _run("train", "gmm", "--gmm-components", "0", "--out-dir", str(tmp_path / "never"))
    assert r.returncode == 2 and "--gmm-components 0" in r.stderr and not (tmp_path / "never").exists()
    r = _run("train", "gmm", "--gmm-untwisted", "LeftArm,LeftElbo", "--out-dir", str(tmp_path / "never"))
    assert r.returncode == 2 and "LeftElbo" in r.stderr and not (tmp_path / "never").exists()
    r = _run("train", "gmm", "--gmm-twist-sd-scale", "-1", "--out-dir", str(tmp_path / "never"))
    assert r.returncode == 2 and "--gmm-twist-sd-scale" in r.stderr and not (tmp_path / "never").exists()
