"""The first run: cache folders by platformdirs / XDG, anny's data removed after the build unless it
was there before or kept on request, and a lock so two first runs do not both build.

The real anny build (two minutes, ~780 MB) is replaced by a stand-in that writes anny-like files
and links the real compact cache; the shared caches are never touched.
"""

from __future__ import annotations

import threading
import time

import pytest

import smplify.body.anny_cache as ac


@pytest.fixture
def real_cache():
    path = ac.cache_path()
    if not path.is_file():
        pytest.skip("no anny cache built yet (smplify cache build)")
    return path


@pytest.fixture
def folders(monkeypatch, tmp_path, real_cache):
    monkeypatch.delenv("SMPLIFY_CACHE_DIR", raising=False)
    monkeypatch.delenv("ANNY_CACHE_DIR", raising=False)
    monkeypatch.delenv("SMPLIFY_KEEP_ANNY_DATA", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    calls = []

    def fake_build(path, verbose=True):  # what build_cache leaves: anny's files and our cache
        calls.append(path)
        (ac.anny_cache_dir() / "v14").mkdir(parents=True, exist_ok=True)
        (ac.anny_cache_dir() / "v14" / "load_data_new.safetensors").write_bytes(b"0" * 100)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.symlink_to(real_cache)
        return path

    monkeypatch.setattr(ac, "build_cache", fake_build)
    monkeypatch.setattr(ac, "_installed_anny_version", lambda: ac.load_cache(real_cache)["meta"]["anny_version"])
    return tmp_path / "xdg", calls


def test_the_folders_follow_xdg_cache_home(folders):
    xdg, _ = folders
    assert ac.cache_dir() == xdg / "smplify" and ac.anny_cache_dir() == xdg / "anny"
    assert ac.cache_path().parent == xdg / "smplify"


def test_a_first_run_leaves_only_the_compact_cache(folders, capsys):
    xdg, calls = folders
    old = xdg / "anny" / "v14" / "load_data_old.safetensors"  # anny data of another program: kept
    old.parent.mkdir(parents=True)
    old.write_bytes(b"x")
    assert ac.ensure_cache()["template"].shape == (13718, 3)
    assert len(calls) == 1 and old.exists() and not (xdg / "anny" / "v14" / "load_data_new.safetensors").exists()
    assert "deleted" in capsys.readouterr().err


def test_keep_anny_data_keeps_it(folders, monkeypatch):
    xdg, _ = folders
    monkeypatch.setenv("SMPLIFY_KEEP_ANNY_DATA", "1")
    ac.ensure_cache(verbose=False)
    assert (xdg / "anny" / "v14" / "load_data_new.safetensors").exists()


def test_a_second_first_run_waits_for_the_first(folders, capsys):
    from filelock import FileLock

    _, calls = folders
    path = ac.cache_path()
    path.parent.mkdir(parents=True)
    lock = FileLock(str(path.with_suffix(".lock")))
    lock.acquire()  # "the first run" is building
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("data", ac.ensure_cache()))
    t.start()
    time.sleep(1.0)
    assert t.is_alive() and "data" not in out  # waiting
    ac.build_cache(path)  # the first run finishes its cache ...
    lock.release()  # ... and lets go
    t.join(timeout=60)
    assert out["data"]["faces"].shape[1] == 3 and len(calls) == 1  # the second one did not build again
    assert "another smplify is building" in capsys.readouterr().err
