"""Command-line conventions: options anywhere, --version, --help, suggestions, --layout with JSON."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import smplify
from smplify.cli.main import main, parse

FAST = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2", "--no-capsules",
        "--no-render", "--mesh-format", "none", "--no-npz"]


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    """A grey photo and its person as COCO-17 CSV and as an OpenPose BODY_25 JSON."""
    d = tmp_path_factory.mktemp("conv")
    cv2.imwrite(str(d / "a.jpg"), np.full((480, 640, 3), 128, np.uint8))
    xy = np.array([[320, 80], [330, 70], [310, 70], [340, 75], [300, 75], [360, 120], [280, 120], [380, 180],
                   [260, 180], [390, 240], [250, 240], [345, 250], [295, 250], [350, 330], [290, 330],
                   [355, 410], [285, 410]], float)
    np.savetxt(d / "a.csv", np.c_[xy, np.ones(17)], delimiter=",", fmt="%.2f")
    from smplify.keypoints import Keypoints2D

    body25 = Keypoints2D("coco17", xy, np.ones(17)).to_layout("body25")
    rows = np.c_[body25.xy, body25.conf].ravel().tolist()
    (d / "a_keypoints.json").write_text(json.dumps({"version": 1.3, "people": [{"pose_keypoints_2d": rows}]}))
    return d


def test_options_before_between_and_after_the_inputs_are_one_run():
    a = parse(["--out", "o/", "a.jpg", "b.jpg"])
    b = parse(["a.jpg", "--out", "o/", "b.jpg"])
    c = parse(["fit", "a.jpg", "b.jpg", "--out", "o/"])
    assert a.inputs == b.inputs == c.inputs == ["a.jpg", "b.jpg"] and a.out == b.out == c.out == "o/"
    assert parse(["--debug", "--out", "o/", "a.jpg"]).debug


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"smplify {smplify.__version__}"


def test_help_lists_the_fit_options(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for flag in ("--out", "--keypoints", "--focal", "--pose-prior", "--threads", "--max-people", "--views",
                 "--every", "detect", "cache"):
        assert flag in out, flag


def test_a_mistyped_flag_gets_a_suggestion(capsys):
    with pytest.raises(SystemExit) as e:
        main(["a.jpg", "--ouput", "o/"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "(did you mean --out?)" in err
    assert len(err.strip().splitlines()) == 1


def test_layout_body25_agrees_with_an_openpose_json(photo, tmp_path):
    out = tmp_path / "o"
    argv = [str(photo / "a.jpg"), "--keypoints", str(photo / "a_keypoints.json"), "--out", str(out), *FAST]
    assert main([*argv, "--layout", "body25"]) == 0
    doc = json.loads((out / "a" / "result.json").read_text())
    assert doc["layout"] == "body25" and doc["people"][0]["ok"]


def test_layout_that_contradicts_the_json_file_is_one_line_error(photo, tmp_path, capsys):
    argv = [str(photo / "a.jpg"), "--keypoints", str(photo / "a_keypoints.json"), "--out", str(tmp_path / "o"),
            "--layout", "h36m17", *FAST]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contradicts" in err[0] and "a_keypoints.json" in err[0] and "body25" in err[0]


def test_threads_map_onto_the_fit_config_for_photos_and_videos():
    from smplify.cli.fit_flags import config_from_args
    from smplify.cli.video_args import _kwargs
    from smplify.fitting.config import FitConfig

    default = parse(["a.jpg"])
    assert config_from_args(default).threads == FitConfig().threads == 1  # the library's default, not torch's
    assert config_from_args(parse(["a.jpg", "--threads", "2"])).threads == 2
    assert _kwargs(parse(["clip.mp4", "--threads", "3"]))["config"].threads == 3
    assert _kwargs(parse(["clip.mp4"]))["config"].threads == FitConfig().threads
