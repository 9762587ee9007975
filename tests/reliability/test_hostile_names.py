"""Nothing is ever written outside --out, whatever the inputs are called: dots, separators,
control characters, unicode, very long names, names differing only in case, collisions, symlinks."""

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from smplify.cli.main import main
from smplify.util.out_paths import MAX_NAME_BYTES, inside, output_names, safe_name
from smplify.errors import OutputError

FAST = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2", "--no-render"]

# File names as they lie on disk (Linux allows any byte but '/' and NUL in a name).
HOSTILE = ["...jpg", "..jpg", ".jpg", ". .jpg", "..\\..\\evil.jpg", "a\nb.jpg", "tab\there.jpg",
           "ünïcødé ß.jpg", "名前.jpg", "x" * 250 + ".jpg", "😀" * 62 + ".jpg", "Case.jpg", "case.jpg",
           "-rf.jpg", "$(touch pwned).jpg", "input.jpg", "img-2.jpg", ".hidden.jpg", "con.jpg", " lead.jpg"]


def test_names_are_safe_distinct_and_short():
    paths = [Path("d") / n for n in HOSTILE] + [Path("/etc/passwd"), Path("a/img.jpg"), Path("b/img.jpg"),
                                                  Path("a/../img.jpg"), Path("c/img.png")]
    names = output_names(paths)
    assert len(names) == len(paths) >= 15
    assert len({n.casefold() for n in names}) == len(names)  # distinct, even on case-insensitive folders
    for n in names:
        assert n and n not in (".", "..") and not n.startswith((".", " ")) and not n.endswith((".", " "))
        assert "/" not in n and "\\" not in n and "\x00" not in n and "\n" not in n
        assert len(n.encode()) <= MAX_NAME_BYTES + 8
        assert Path(n).name == n and not Path(n).is_absolute()


def test_the_documented_collision_rule():
    assert output_names(["a/img.jpg", "b/img.jpg", "img-2.jpg"]) == ["img", "img-2", "img-2-2"]
    assert output_names(["a.jpg", "a.png"]) == ["a_jpg", "a_png"]
    assert output_names(["Case.jpg", "case.jpg"]) == ["Case", "case-2"]
    assert output_names(["...jpg", "input.jpg"]) == ["input", "input-2"]
    assert safe_name("😀" * 62).encode() == ("😀" * 30).encode()  # cut at a character boundary


def test_inside_refuses_paths_that_leave_out(tmp_path):
    out = tmp_path / "out"
    (out / "link").parent.mkdir()
    (out / "link").symlink_to(tmp_path)
    assert inside(out, out / "a" / "b.json") == out / "a" / "b.json"
    for bad in (out / ".." / "x", out / "link" / "x", Path("/etc/passwd")):
        with pytest.raises(OutputError, match="outside the output folder"):
            inside(out, bad)


def _files(d: Path) -> set[Path]:
    return {p for p in d.rglob("*")}


@pytest.fixture(scope="module")
def hostile_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    img = np.full((64, 64, 3), 128, np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    for n in HOSTILE:
        (d / "in" / "sub").mkdir(parents=True, exist_ok=True)
        (d / "in" / n).write_bytes(buf.tobytes())
    (d / "in" / "sub" / "case.jpg").write_bytes(buf.tobytes())  # a collision across folders
    return d


@pytest.mark.parametrize("command", ["fit", "detect"])
def test_cli_writes_every_hostile_input_inside_out(hostile_dir, tmp_path, command, capsys):
    before = _files(hostile_dir)
    inputs = [str(hostile_dir / "in" / n) for n in HOSTILE] + [str(hostile_dir / "in" / "sub" / "case.jpg")]
    out = hostile_dir / f"out_{command}"
    args = [*inputs, "--out", str(out), *FAST] if command == "fit" else ["detect", *inputs, "--out", str(out)]
    assert main(args) == 0
    made = _files(hostile_dir) - before
    assert made and all(out in p.parents or p == out for p in made), sorted(map(str, made - {out}))[:5]
    if command == "fit":
        results = list(out.glob("*/result.json"))
        assert len(results) == len(inputs)  # one folder each: nothing overwritten
    else:
        assert len(list(out.glob("*_keypoints.json"))) == len(inputs)


def test_symlink_inside_out_is_not_followed(hostile_dir, tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "input").symlink_to(elsewhere)  # where `...jpg` would write
    rc = main([str(hostile_dir / "in" / "...jpg"), "--out", str(out), *FAST])
    assert rc == 1
    assert "outside the output folder" in capsys.readouterr().err
    assert list(elsewhere.iterdir()) == []


def _video(path: Path, n: int = 6):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 64))
    for i in range(n):
        w.write(np.full((64, 64, 3), 40 + 10 * i, np.uint8))
    w.release()


def test_video_named_dots_writes_inside_out(tmp_path, capsys):
    src = tmp_path / "v"
    src.mkdir()
    _video(src / "...mp4")
    out = tmp_path / "out"
    before = _files(tmp_path)
    main([str(src / "...mp4"), "--out", str(out), *FAST])
    made = _files(tmp_path) - before
    assert made and all(out in p.parents or p == out for p in made), sorted(map(str, made))[:5]
    assert (out / "video").is_dir()


def test_video_checkpoints_do_not_follow_a_symlink_out(tmp_path, capsys):
    _video(tmp_path / "clip.mp4")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "out" / "clip").mkdir(parents=True)
    os.symlink(elsewhere, tmp_path / "out" / "clip" / "windows")
    assert main([str(tmp_path / "clip.mp4"), "--out", str(tmp_path / "out"), *FAST]) != 0
    assert list(elsewhere.iterdir()) == []
