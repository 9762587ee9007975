"""`smplify IMAGE --height M`: the person's known height sizes the fitted body; bad values fail in one line."""

import json

import cv2
import numpy as np
import pytest
import torch

from smplify.cli.main import main


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A blank image and a CSV of COCO-17 keypoints of a 1.85 m anny body 4 m away."""
    from smplify.body.registry import load_body_model
    from smplify.body.stature import shape_for_height
    from smplify.camera import Camera, project_points
    from smplify.fitting.init import yaw_rotvec

    d = tmp_path_factory.mktemp("height")
    body = load_body_model("anny")
    cam = Camera.from_fov(480, 640, 55.0)
    with torch.no_grad():
        out = body(torch.zeros(1, 30, 3), shape_for_height(body, 1.85)[None], yaw_rotvec(torch.tensor([0.2])),
                   torch.tensor([[0.0, 0.1, 4.0]]), layout="coco17")
    xy = project_points(out.keypoints, cam.K_tensor())[0].numpy()
    img = d / "person.png"
    cv2.imwrite(str(img), np.full((640, 480, 3), 128, np.uint8))
    csv = d / "person.csv"
    np.savetxt(csv, np.c_[xy, np.ones(17)], delimiter=",", fmt="%.3f")
    return img, csv, body


def _fit(img, csv, out, *extra):
    return main([str(img), "--keypoints", str(csv), "--layout", "coco17", "--fov", "55", "--out", str(out),
                 "--pose-prior", "l2", "--no-capsules", "--hypotheses", "1", "--no-render", *extra])


def test_height_flag_sizes_the_body(scene, tmp_path):
    from smplify.body.stature import stature

    img, csv, body = scene
    assert _fit(img, csv, tmp_path / "out", "--height", "1.85") == 0
    person = json.loads((tmp_path / "out" / "person" / "result.json").read_text())["people"][0]
    h = float(stature(body, torch.tensor([person["shape"]], dtype=torch.float32))[0])
    assert abs(h - 1.85) < 0.0185
    assert 0 < person["quality"]["depth_sd_m"] < 0.05


@pytest.mark.parametrize("bad", ["185", "tall", "1.8,,0.1"])
def test_bad_height_fails_in_one_line(scene, tmp_path, capsys, bad):
    img, csv, _ = scene
    with pytest.raises(SystemExit) as e:
        _fit(img, csv, tmp_path / "bad", "--height", bad)
    assert e.value.code != 0
    err = capsys.readouterr().err
    assert "--height" in err and "metres" in err
    assert not (tmp_path / "bad").exists()
