"""The compact anny cache: bad files give clear errors or get rebuilt; the CLI and the registry."""

from __future__ import annotations

import pytest
import torch

from smplify.body import anny_cache as ac
from smplify.body.registry import load_body_model
from smplify.errors import ConfigError, ModelFileError


def test_missing_file_names_it(tmp_path):
    f = tmp_path / "nope.pt"
    with pytest.raises(ModelFileError, match=str(f)):
        ac.load_cache(f)


def test_corrupt_file_names_it(tmp_path):
    f = tmp_path / "anny_cmu_mb_v2.pt"
    f.write_bytes(b"not a torch file")
    with pytest.raises(ModelFileError, match=f"{f}.*corrupt"):
        ac.load_cache(f)


def test_incomplete_file_names_it(tmp_path):
    f = tmp_path / "anny_cmu_mb_v2.pt"
    torch.save({"meta": {"cache_version": ac.CACHE_VERSION}}, f)
    with pytest.raises(ModelFileError, match=f"{f} lacks"):
        ac.load_cache(f)


def test_cache_dir_env(monkeypatch, tmp_path):
    monkeypatch.setenv("SMPLIFY_CACHE_DIR", str(tmp_path))
    assert ac.cache_path() == tmp_path / "anny_cmu_mb_v2.pt"
    monkeypatch.setenv("ANNY_CACHE_DIR", str(tmp_path / "a"))
    assert ac.anny_cache_dir() == tmp_path / "a"


def test_prune_refuses_without_our_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("SMPLIFY_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("ANNY_CACHE_DIR", str(tmp_path / "anny"))
    with pytest.raises(ModelFileError, match="refusing to prune"):
        ac.prune_anny_cache()


@pytest.mark.slow
def test_corrupt_default_cache_is_rebuilt(monkeypatch, tmp_path, capsys):
    if not any(ac.anny_cache_dir().glob("*/build_compact_model_data_*.safetensors")):
        pytest.skip("anny's own model data is not built (run `smplify cache build`)")
    monkeypatch.setenv("SMPLIFY_CACHE_DIR", str(tmp_path))
    ac.cache_path().write_bytes(b"\x00garbage")
    data = ac.ensure_cache()
    assert data["template"].shape == (13718, 3) and data["template"].dtype == torch.float32
    err = capsys.readouterr().err
    assert "corrupt" in err and "rebuilding" in err and str(ac.cache_path()) in err
    assert ac.load_cache()["faces"].shape[1] == 3


def test_unknown_model_spec():
    with pytest.raises(ConfigError, match="unknown body model"):
        load_body_model("mano")
    with pytest.raises(ConfigError):
        load_body_model("smpl")  # needs a path


def test_cache_info_command(capsys):
    from smplify.cli.main import main

    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert f"anny_cmu_mb_v{ac.CACHE_VERSION}.pt" in out and "anny's own cache" in out


def test_cache_of_another_anny_version_is_rebuilt(monkeypatch, capsys):
    if not ac.cache_path().is_file():
        pytest.skip("no anny cache built yet")
    calls = []
    monkeypatch.setattr(ac, "_installed_anny_version", lambda: "0.0.0-test")
    monkeypatch.setattr(ac, "build_cache", lambda path, verbose=True: calls.append(path))
    ac.ensure_cache()
    assert calls == [ac.cache_path()]
    assert "0.0.0-test is installed; rebuilding" in capsys.readouterr().err


def test_smpl_specs_go_to_the_smpl_loader():
    with pytest.raises(ModelFileError, match="SMPL_NEUTRAL.pkl"):
        load_body_model("smpl:/nonexistent/SMPL_NEUTRAL.pkl")


def test_cache_build_command_when_built(capsys):
    from smplify.cli.main import main

    if not ac.cache_path().is_file():
        pytest.skip("no anny cache built yet")
    assert main(["cache", "build"]) == 0
    assert "already built" in capsys.readouterr().out


def test_prune_deletes_only_anny_data(monkeypatch, tmp_path, capsys):
    real = ac.cache_path()
    if not real.is_file():
        pytest.skip("no anny cache built yet")
    ours, theirs = tmp_path / "ours", tmp_path / "anny"
    (theirs / "v14").mkdir(parents=True)
    ours.mkdir()
    (ours / real.name).symlink_to(real)
    big = theirs / "v14" / "load_data_x.safetensors"
    big.write_bytes(b"0" * 1000)
    keep = theirs / "v14" / "notes.txt"
    keep.write_text("x")
    monkeypatch.setenv("SMPLIFY_CACHE_DIR", str(ours))
    monkeypatch.setenv("ANNY_CACHE_DIR", str(theirs))
    from smplify.cli.main import main

    assert main(["cache", "build", "--prune"]) == 0
    assert not big.exists() and keep.exists() and real.is_file()
    assert "freed" in capsys.readouterr().out


def test_stale_caches_of_other_versions_are_removed(tmp_path):
    cur = tmp_path / f"anny_cmu_mb_v{ac.CACHE_VERSION}.pt"
    old = tmp_path / "anny_cmu_mb_v1.pt"
    other = tmp_path / "anny_cmu_mb_v1_backup.pt"  # not ours: kept
    newer = tmp_path / f"anny_cmu_mb_v{ac.CACHE_VERSION + 1}.pt"  # a newer smplify's: kept
    for f in (cur, old, other, newer):
        f.write_bytes(b"x")
    assert ac.remove_stale_caches(cur, verbose=False) == [old]
    assert cur.exists() and other.exists() and newer.exists() and not old.exists()
