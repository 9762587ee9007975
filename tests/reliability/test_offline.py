"""No network at run time: a fit and a video in-process under a socket guard, and a CLI fit in a
network-less namespace (``unshare -n``, root only) whose home holds no ``.cache/Microsoft`` after it."""

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from smplify.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
SKIER = ROOT / "samples" / "skier.jpg"
VIDEO = ROOT / "samples" / "pose2sim_single_person.mp4"
FAST = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2", "--no-render"]


class NetworkUsed(AssertionError):
    pass


@pytest.fixture
def no_network(monkeypatch):
    """Any Python-level connect, DNS lookup or datagram send fails the test (and is recorded)."""
    calls = []

    def refuse(name):
        def f(*a, **k):
            calls.append((name, a[1:2] if name.startswith("socket.") else a[:1]))
            raise NetworkUsed(f"network call at run time: {name}{a[1:2] or a[:1]}")
        return f

    for name in ("connect", "connect_ex", "sendto"):
        monkeypatch.setattr(socket.socket, name, refuse(f"socket.{name}"))
    for name in ("getaddrinfo", "gethostbyname", "gethostbyname_ex", "create_connection"):
        monkeypatch.setattr(socket, name, refuse(name))
    yield calls
    assert calls == []


def test_guard_catches_a_connect(no_network):
    with pytest.raises(NetworkUsed):
        socket.getaddrinfo("mobile.events.data.microsoft.com", 443)
    no_network.clear()


def test_onnxruntime_telemetry_is_off_before_it_loads():
    import smplify  # noqa: F401  (installs the offline environment)

    assert os.environ.get("ORT_DISABLE_TELEMETRY") == "1"
    # A fresh interpreter: the variable is set by `import smplify` before onnxruntime can load.
    code = ("import sys, os, smplify; assert 'onnxruntime' not in sys.modules; "
            "import onnxruntime; print(os.environ['ORT_DISABLE_TELEMETRY'])")
    env = {k: v for k, v in os.environ.items() if k != "ORT_DISABLE_TELEMETRY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"


def test_fit_and_video_in_process_make_no_network_call(no_network, tmp_path, capsys):
    assert main([str(SKIER), "--out", str(tmp_path / "img"), *FAST]) == 0
    assert (tmp_path / "img" / "skier" / "result.json").is_file()
    assert main([str(VIDEO), "--end", "4", "--out", str(tmp_path / "vid"), *FAST]) == 0
    assert any((tmp_path / "vid").rglob("*.json"))


def _can_unshare() -> bool:
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    return subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _can_unshare(), reason="needs root and a working `unshare -n`")
def test_cli_fit_in_a_network_less_namespace_leaves_no_microsoft_cache(tmp_path):
    home = tmp_path / "home"
    (home / ".cache").mkdir(parents=True)
    real = Path.home() / ".cache"
    for name in ("anny", "smplify"):  # the built body-model caches, shared read-only
        if (real / name).exists():
            (home / ".cache" / name).symlink_to(real / name)
    env = {**os.environ, "HOME": str(home)}
    env.pop("ORT_DISABLE_TELEMETRY", None)
    env.pop("XDG_CACHE_HOME", None)
    smplify = Path(sys.executable).with_name("smplify")
    r = subprocess.run(["unshare", "-n", str(smplify), str(SKIER), "--out", str(tmp_path / "o"), *FAST],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "o" / "skier" / "result.json").is_file()
    assert not (home / ".cache" / "Microsoft").exists()
