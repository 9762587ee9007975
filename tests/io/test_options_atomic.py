"""OutputOptions flags and the atomic write helpers."""

from __future__ import annotations

import argparse
import os

import numpy as np
import pytest

from smplify.errors import ConfigError, OutputError
from smplify.util.atomic import atomic_path, atomic_save_npz, atomic_write_text, ensure_output_dir
from smplify.io.options import VIEW_NAMES, OutputOptions, add_output_arguments


def parse(*argv):
    p = argparse.ArgumentParser()
    add_output_arguments(p)
    return OutputOptions.from_args(p.parse_args(list(argv)))


def test_defaults_and_flags():
    d = parse()
    assert d == OutputOptions() and d.views == VIEW_NAMES and d.alpha == 0.7 and not d.world
    o = parse("--views", "overlay,report", "--mesh-format", "glb,PLY", "--colors", "red", "#00ff00",
              "--alpha", "0.4", "--render-scale", "0.5", "--world", "--renderer", "software", "--no-npz")
    assert o.views == ("overlay", "report") and o.mesh_formats == ("glb", "ply")
    assert o.colors[1] == (0.0, 1.0, 0.0) and o.alpha == 0.4 and o.scale == 0.5
    assert o.world and o.renderer == "software" and not o.write_npz
    assert parse("--no-render").views == () and parse("--mesh-format", "none").mesh_formats == ()
    assert OutputOptions.from_args(argparse.Namespace()) == OutputOptions()  # parser without our flags
    assert parse("--max-side", "0").picture_scale(8000, 6000) == 1.0
    assert OutputOptions(scale=2.0).picture_scale(4000, 3000) == 2048 / 4000  # capped after scale
    assert OutputOptions(scale=0.5).picture_scale(640, 480) == 0.5


@pytest.mark.parametrize("argv, match", [
    (("--views", "overlay,sideways"), "unknown view 'sideways'"),
    (("--mesh-format", "fbx"), "unknown mesh format 'fbx'"),
    (("--alpha", "1.5"), "alpha"),
    (("--render-scale", "0"), "render-scale"),
    (("--max-side", "-5"), "max-side"),
    (("--colors", "octarine"), "unknown colour 'octarine'"),
])
def test_bad_flags(argv, match):
    with pytest.raises(ConfigError, match=match):
        parse(*argv)


def test_atomic_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    atomic_save_npz(tmp_path / "x.npz", {"a": np.arange(3)})
    assert np.load(tmp_path / "x.npz")["a"].tolist() == [0, 1, 2]
    mode = os.stat(target).st_mode & 0o777
    assert mode & 0o044  # readable by others (umask permitting), not mkstemp's 0600


def test_ensure_output_dir(tmp_path):
    assert ensure_output_dir(tmp_path / "a" / "b").is_dir()
    f = tmp_path / "f"
    f.write_text("")
    with pytest.raises(OutputError, match="existing file"):
        ensure_output_dir(f)
    with pytest.raises(OutputError, match=str(f / "sub")):
        ensure_output_dir(f / "sub")


def test_atomic_parents_and_torch_save(tmp_path):
    torch = pytest.importorskip("torch")
    from smplify.util.atomic import atomic_torch_save, atomic_write_bytes

    with pytest.raises(OutputError, match="missing"):  # no folder made unless asked
        atomic_write_bytes(tmp_path / "missing" / "a.bin", b"x")
    assert atomic_write_bytes(tmp_path / "new" / "a.bin", b"x", parents=True).read_bytes() == b"x"
    out = atomic_torch_save(tmp_path / "deep" / "er" / "t.pt", {"w": torch.arange(3)}, parents=True)
    assert torch.load(out, weights_only=True)["w"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in out.parent.iterdir()) == ["t.pt"]  # no temporary file left
    with pytest.raises(Exception):
        atomic_torch_save(tmp_path / "bad.pt", {"f": lambda: 0})  # torch.save cannot pickle a lambda
    assert not list(tmp_path.glob("*bad*"))


def test_atomic_imports_no_heavy_modules():
    import subprocess
    import sys

    code = ("import sys, smplify.io, smplify.util.atomic, smplify.io.options; "
            "print(sorted(m for m in ('torch', 'cv2', 'trimesh', 'numpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
