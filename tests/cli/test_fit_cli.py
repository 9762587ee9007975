"""`smplify IMAGE --keypoints FILE` end to end: result.json written atomically, errors in one line."""

import json

import cv2
import numpy as np
import pytest

from smplify.cli.main import main


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A blank image and a CSV of COCO-17 keypoints of a synthetic anny body."""
    import torch

    from smplify.body.registry import load_body_model
    from smplify.camera import Camera, project_points
    from smplify.fitting.init import yaw_rotvec

    d = tmp_path_factory.mktemp("cli")
    body = load_body_model("anny")
    cam = Camera.from_fov(480, 640, 55.0)
    with torch.no_grad():
        out = body(torch.zeros(1, 30, 3), body.shape_default[None], yaw_rotvec(torch.tensor([0.2])),
                   torch.tensor([[0.0, 0.1, 3.5]]), layout="coco17")
    xy = project_points(out.keypoints, cam.K_tensor())[0].numpy()
    img = d / "person.png"
    cv2.imwrite(str(img), np.full((640, 480, 3), 128, np.uint8))
    csv = d / "person.csv"
    np.savetxt(csv, np.c_[xy, np.ones(17)], delimiter=",", fmt="%.3f")
    return d, img, csv, cam


def test_fit_cli_writes_result_json(scene, tmp_path, capsys):
    d, img, csv, cam = scene
    out = tmp_path / "out"
    rc = main([str(img), "--keypoints", str(csv), "--layout", "coco17", "--fov", "55", "--out", str(out),
               "--pose-prior", "l2", "--no-capsules", "--hypotheses", "2", "--no-render"])
    assert rc == 0
    res = out / "person" / "result.json"
    doc = json.loads(res.read_text())
    assert doc["schema"] == "smplify.result" and doc["camera_source"] == "user"
    assert doc["camera"]["fx"] == pytest.approx(cam.fx, rel=1e-6)
    p = doc["people"][0]
    assert p["ok"] and len(p["pose"]) == 30 and len(p["shape"]) == 15 == len(p["shape_names"])
    assert p["quality"]["reproj_median_px"] < 3.0
    assert len(p["keypoints3d"]["xyz"]) == 17 and p["keypoints3d"]["layout"] == "coco17"
    assert not list((out / "person").glob(".tmp*"))  # no temp files left behind
    assert "1/1 people fitted" in capsys.readouterr().out


def test_fit_cli_bad_inputs_are_one_line_errors(scene, tmp_path, capsys):
    d, img, csv, _ = scene
    assert main([str(img), "--keypoints", str(d / "missing.csv"), "--layout", "coco17", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("smplify: error:") and "missing.csv" in err and len(err.strip().splitlines()) == 1
    assert main([str(img), "--keypoints", str(csv), "--layout", "coco17", "--intrinsics", "1,2",
                 "--out", str(tmp_path)]) == 1
    assert "fx,fy,cx,cy" in capsys.readouterr().err
    assert main([str(img), "--keypoints", str(csv), "--layout", "coco17", "--fix-shape", "beta0",
                 "--out", str(tmp_path / "o"), "--no-render"]) == 1
    err = capsys.readouterr().err
    assert "beta0" in err and "torso_length" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "person" / "result.json").exists()


def test_fit_cli_not_enough_keypoints(scene, tmp_path):
    d, img, csv, _ = scene
    bad = d / "bad.csv"
    a = np.zeros((17, 3))
    a[:3] = (100, 100, 1.0)
    np.savetxt(bad, a, delimiter=",")
    rc = main([str(img), "--keypoints", str(bad), "--layout", "coco17", "--out", str(tmp_path), "--no-render"])
    assert rc == 0
    doc = json.loads((tmp_path / "person" / "result.json").read_text())
    p = doc["people"][0]
    assert p["ok"] is False and p["pose"] is None
    assert "not enough keypoints" in p["quality"]["warnings"][0]


def test_prior_switches_reach_the_config():
    import argparse

    from smplify.cli.fit_command import add_arguments
    from smplify.cli.fit_flags import config_from_args

    ap = argparse.ArgumentParser()
    add_arguments(ap)
    default = config_from_args(ap.parse_args(["x.jpg"])).priors
    assert default.gravity and default.capsules and default.bending
    off = config_from_args(ap.parse_args(["x.jpg", "--no-gravity", "--no-capsules", "--no-bending"])).priors
    assert not (off.gravity or off.capsules or off.bending)
    assert off.pose_prior == default.pose_prior
    assert config_from_args(ap.parse_args(["x.jpg"])).optimizer.polish_iters == 0
    assert config_from_args(ap.parse_args(["x.jpg", "--converge"])).optimizer.polish_iters == 100


def test_local_change_flags_reach_the_config():
    import argparse

    from smplify.body.anny_model import LOCAL_NAMES
    from smplify.cli.fit_command import add_arguments
    from smplify.cli.fit_flags import config_from_args

    ap = argparse.ArgumentParser()
    add_arguments(ap)
    assert config_from_args(ap.parse_args(["x.jpg"])).fixed_shape is None  # the body's defaults
    assert config_from_args(ap.parse_args(["x.jpg", "--fit-local-changes"])).fixed_shape == ()
    assert config_from_args(ap.parse_args(["x.jpg", "--hold-local-changes"])).fixed_shape == LOCAL_NAMES
    with pytest.raises(SystemExit):  # one or the other
        ap.parse_args(["x.jpg", "--fit-local-changes", "--hold-local-changes"])
