"""Bad input through the real CLI: one ``smplify: error:`` line naming the file and the fix, a
non-zero exit, no half-written output, and the finished images of a batch kept."""

import json
import shutil

import cv2
import numpy as np
import pytest

from smplify.cli.main import main

FAST = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2", "--no-capsules",
        "--no-render"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A good image and COCO-17 CSV, plus one file per kind of bad input."""
    d = tmp_path_factory.mktemp("bad")
    img = np.full((480, 640, 3), 128, np.uint8)
    cv2.circle(img, (320, 240), 60, (40, 90, 200), -1)
    cv2.imwrite(str(d / "good.jpg"), img)
    xy = np.array([[320, 80], [330, 70], [310, 70], [340, 75], [300, 75], [360, 120], [280, 120], [380, 180],
                   [260, 180], [390, 240], [250, 240], [345, 250], [295, 250], [350, 330], [290, 330],
                   [355, 410], [285, 410]], float)
    np.savetxt(d / "good.csv", np.c_[xy, np.ones(17)], delimiter=",", fmt="%.2f")
    nan = np.c_[xy, np.ones(17)]
    nan[3:6, :2] = np.nan
    nan[8, 0] = np.inf
    np.savetxt(d / "nan.csv", nan, delimiter=",", fmt="%.2f")
    np.savetxt(d / "conf0.csv", np.c_[xy, np.zeros(17)], delimiter=",", fmt="%.2f")
    (d / "text.jpg").write_text("not an image\n")
    raw = (d / "good.jpg").read_bytes()
    (d / "trunc.jpg").write_bytes(raw[: len(raw) // 4])
    (d / "empty.jpg").write_bytes(b"")
    (d / "batch").mkdir()
    shutil.copy(d / "good.jpg", d / "batch" / "a_good.jpg")
    (d / "batch" / "b_bad.jpg").write_text("junk")
    (d / "noimg").mkdir()
    (d / "noimg" / "notes.txt").write_text("x")
    (d / "bad.json").write_text('{"people": [{"pose_keypoints_2d": [1, 2,')
    (d / "wrongn.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": [1.0] * 20}]}))
    (d / "wrongcols.csv").write_text("1,2\n3,4\n")
    (d / "afile").write_text("x")
    (d / "corrupt.pkl").write_bytes(b"garbage" * 10)
    (d / "corrupt.mp4").write_bytes(bytes(range(256)) * 20)
    return d


def _one_error_line(err: str, *needles: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip() and not ln.startswith("smplify: note:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("smplify: error:") and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _files_under(path):
    return sorted(p.name for p in path.rglob("*") if p.is_file()) if path.exists() else []


@pytest.mark.parametrize("name, needle", [("missing.jpg", "does not exist"), ("text.jpg", "cannot decode"),
                                          ("trunc.jpg", "cannot decode"), ("empty.jpg", "cannot decode")])
def test_bad_image_is_one_line_and_writes_nothing(files, tmp_path, capsys, name, needle):
    out = tmp_path / "out"
    rc = main([str(files / name), "--keypoints", str(files / "good.csv"), "--layout", "coco17", "--out", str(out),
               *FAST])
    assert rc == 1
    _one_error_line(capsys.readouterr().err, name, needle)
    assert _files_under(out) == []


def test_batch_keeps_the_finished_image_and_names_the_bad_one(files, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main([str(files / "batch"), "--keypoints", str(files / "good.csv"), "--layout", "coco17",
               "--out", str(out), *FAST])
    assert rc == 1
    cap = capsys.readouterr()
    errors = [ln for ln in cap.err.splitlines() if ln.startswith("smplify: error:")]
    assert len(errors) == 1 and "b_bad.jpg" in errors[0] and errors[0].count("b_bad.jpg") == 1
    assert "1 of 2 images failed" in cap.err
    assert json.loads((out / "a_good" / "result.json").read_text())["people"][0]["ok"]
    assert not (out / "b_bad").exists() and not list(out.rglob(".tmp*"))


def test_folder_without_images(files, tmp_path, capsys):
    assert main([str(files / "noimg"), "--out", str(tmp_path / "o"), *FAST]) == 1
    _one_error_line(capsys.readouterr().err, "noimg", "no image files")


@pytest.mark.parametrize("kp, layout, needle", [
    ("bad.json", None, "not valid JSON"), ("wrongn.json", None, "20 values"),
    ("wrongcols.csv", "coco17", "2 values"), ("missing.csv", "coco17", "check the --keypoints path")])
def test_bad_keypoint_files(files, tmp_path, capsys, kp, layout, needle):
    out = tmp_path / "out"
    rc = main([str(files / "good.jpg"), "--keypoints", str(files / kp), *(["--layout", layout] if layout else []),
               "--out", str(out), *FAST])
    assert rc == 1
    _one_error_line(capsys.readouterr().err, kp, needle)
    assert not (out / "good").exists()


@pytest.mark.parametrize("kp, layout, needle", [
    ("missing.csv", "coco17", "does not exist"), ("bad.json", None, "not valid JSON"),
    ("good.csv", None, "--layout NAME"), ("good.jpg", None, "not a keypoint file"),
    ("noimg", "coco17", "keypoint format of folder")])
def test_keypoint_file_error_is_reported_once_for_a_batch(files, tmp_path, capsys, kp, layout, needle):
    rc = main([str(files / "batch"), "--keypoints", str(files / kp), *(["--layout", layout] if layout else []),
               "--out", str(tmp_path / "o"), *FAST])
    assert rc == 1
    line = _one_error_line(capsys.readouterr().err, kp, needle)
    assert "--detector" not in line  # the message speaks of --keypoints / --layout, the flags the user gave
    assert _files_under(tmp_path / "o") == []


def test_nan_and_inf_coordinates_are_missing_points(files, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([str(files / "good.jpg"), "--keypoints", str(files / "nan.csv"), "--layout", "coco17",
                 "--out", str(out), *FAST]) == 0
    p = json.loads((out / "good" / "result.json").read_text())["people"][0]
    assert p["ok"] and np.isfinite(np.asarray(p["pose"], float)).all()
    assert np.isfinite(np.asarray(p["transl"], float)).all()


def test_all_confidence_zero_file_is_an_empty_documented_result(files, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([str(files / "good.jpg"), "--keypoints", str(files / "conf0.csv"), "--layout", "coco17",
                 "--out", str(out), *FAST]) == 0
    assert "no person in" in capsys.readouterr().out
    assert json.loads((out / "good" / "result.json").read_text())["people"] == []


def test_api_people_without_enough_keypoints_get_no_nan_parameters():
    from smplify.api import fit_keypoints
    from smplify.camera import Camera
    from smplify.fitting.config import FitConfig
    from smplify.keypoints import Keypoints2D

    xy = np.full((17, 2), 200.0, np.float32)
    zero = Keypoints2D("coco17", xy, np.zeros(17, np.float32))
    bad_xy = xy.copy()
    bad_xy[3:] = np.nan
    bad_xy[0] = np.inf
    nan = Keypoints2D("coco17", bad_xy, np.ones(17, np.float32))  # 2 finite points left
    res = fit_keypoints([zero, nan], Camera.from_fov(640, 480, 55.0), config=FitConfig())
    assert len(res.people) == 2
    for p, d in zip(res.people, res.to_dict()["people"]):
        assert p.ok is False and d["pose"] is None
        assert any("not enough keypoints" in w for w in p.quality.warnings)


@pytest.mark.parametrize("out_rel, needle", [("afile", "existing file"), ("afile/sub", "'")])
@pytest.mark.parametrize("command", ["fit", "detect"])
def test_unwritable_out_is_one_line_before_any_work(files, tmp_path, capsys, out_rel, needle, command):
    out = files / out_rel
    if command == "fit":
        argv = [str(files / "batch"), "--keypoints", str(files / "good.csv"), "--layout", "coco17", *FAST]
    else:
        argv = ["detect", str(files / "batch"), "--detector", f"csv:{files / 'good.csv'}",
                "--detector-layout", "coco17"]
    assert main([*argv, "--out", str(out)]) == 1
    line = _one_error_line(capsys.readouterr().err, "afile", "existing file")
    assert "--out" in line
    assert (files / "afile").read_text() == "x"


@pytest.mark.parametrize("flags, needle", [
    (["--model", "blah"], "unknown body model"), (["--model", "smpl:/nonexistent.pkl"], "/nonexistent.pkl"),
    (["--model", "smpl:{d}/corrupt.pkl"], "corrupt.pkl"), (["--layout", "foo17"], "unknown keypoint layout"),
    (["--focal", "-5"], "--focal"), (["--fov", "500"], "--fov 500"), (["--intrinsics", "1,2"], "--intrinsics"),
    (["--intrinsics=-1,1,nan,3"], "positive focal"), (["--sigma", "nan"], "--sigma"),
    (["--threads", "-1"], "--threads")])
def test_bad_settings_fail_once_before_fitting(files, tmp_path, capsys, flags, needle):
    flags = [f.format(d=files) for f in flags]
    argv = [str(files / "batch"), "--keypoints", str(files / "good.csv"), *FAST, "--out", str(tmp_path / "o")]
    if "--layout" not in flags:
        argv += ["--layout", "coco17"]
    assert main([*argv, *flags]) == 1
    _one_error_line(capsys.readouterr().err, needle)
    assert _files_under(tmp_path / "o") == []


def test_argument_errors_are_one_line(files, capsys):
    with pytest.raises(SystemExit) as e:
        main([str(files / "good.jpg"), "--focal", "abc"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--focal" in err and "--help" in err


@pytest.mark.parametrize("name, needle", [("nope.mp4", "does not exist"), ("corrupt.mp4", "re-encode")])
def test_bad_video_is_one_line(files, tmp_path, capsys, name, needle):
    out = tmp_path / "out"
    assert main([str(files / name), "--end", "3", "--no-overlay", "--out", str(out), *FAST]) == 1
    line = _one_error_line(capsys.readouterr().err, name, needle)
    assert "Error:" not in line  # no exception class name
    assert not out.exists() or not any(out.iterdir())  # not even an empty per-video folder


def test_keypoints_flag_with_a_video_is_refused(files, tmp_path, capsys):
    assert main([str(files / "corrupt.mp4"), "--keypoints", str(files / "good.csv"), "--out", str(tmp_path)]) == 1
    _one_error_line(capsys.readouterr().err, "--keypoints", "--detector")


def test_frame_list_with_a_missing_frame_records_it_and_exits_1(files, tmp_path, capsys):
    frames = tmp_path / "frames.txt"
    frames.write_text(f"{files / 'good.jpg'}\n{files / 'missing_frame.jpg'}\n")
    out = tmp_path / "out"
    rc = main([str(frames), "--detector", f"csv:{files / 'good.csv'}", "--detector-layout", "coco17", "--no-overlay",
               "--out", str(out), *FAST])
    assert rc == 1
    errs = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("smplify: error:")]
    assert len(errs) == 1 and "1 of 2 frames failed" in errs[0] and "errors.json" in errs[0]
    assert "missing_frame.jpg" in errs[0]
    recorded = json.loads((out / "frames" / "errors.json").read_text())
    assert [e["frame"] for e in recorded] == [1]
    assert (out / "frames" / "frames" / "000000" / "result.json").is_file()


def test_render_failure_keeps_result_json_and_says_so(files, tmp_path, capsys, monkeypatch):
    import smplify.render.views as views

    def boom(*a, **k):
        raise RuntimeError("GL context lost")

    monkeypatch.setattr(views, "render_overlay", boom)
    out = tmp_path / "out"
    argv = [str(files / "good.jpg"), "--keypoints", str(files / "good.csv"), "--layout", "coco17",
            "--out", str(out), *FAST[:-1], "--views", "overlay", "--renderer", "software"]
    assert main(argv) == 1
    _one_error_line(capsys.readouterr().err, "overlay", "GL context lost", "result.json")
    assert (out / "good" / "result.json").is_file() and not (out / "good" / "overlay.png").exists()


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_flag_shows_the_exception(files, tmp_path, where):
    from smplify.errors import InputFileError

    argv = [str(files / "missing.jpg"), "--keypoints", str(files / "good.csv"), "--layout", "coco17",
            "--out", str(tmp_path)]
    argv = ["--debug", *argv] if where == "before" else [*argv, "--debug"]
    with pytest.raises(InputFileError, match="missing.jpg"):
        main(argv)


def test_bad_overlay_scale_fails_before_fitting(files, tmp_path, capsys):
    assert main([str(files / "corrupt.mp4"), "--overlay-scale", "0", "--out", str(tmp_path / "o")]) == 1
    _one_error_line(capsys.readouterr().err, "--overlay-scale 0")
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_unwritable_out_folder_names_it(files, tmp_path, capsys, monkeypatch):
    import smplify.util.atomic as atomic

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(atomic.tempfile, "mkstemp", denied)  # root ignores chmod: simulate a read-only folder
    out = tmp_path / "ro"
    assert main([str(files / "good.jpg"), "--keypoints", str(files / "good.csv"), "--layout", "coco17",
                 "--out", str(out), *FAST]) == 1
    _one_error_line(capsys.readouterr().err, str(out), "Permission denied", "--out")
    assert _files_under(out) == []
