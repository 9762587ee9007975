"""Intrinsics policy (user > EXIF > default FOV), EXIF focal length, consistency with kornia."""

import math

import kornia
import numpy as np
import pytest
import torch
from PIL import Image

from smplify.camera import DEFAULT_FOV_DEG, Camera, exif_focal_px, project_points, resolve_camera
from smplify.errors import ConfigError


def _jpeg_with_exif(path, size=(400, 300), **tags):
    im = Image.new("RGB", size)
    ex = Image.Exif()
    sub = {}
    for k, v in tags.items():
        sub[{"f35": 0xA405, "f_mm": 0x920A, "xres": 0xA20E, "unit": 0xA210}[k]] = v
    ex[0x8769] = sub
    im.save(path, exif=ex)
    return path


def test_exif_35mm_equivalent(tmp_path):
    p = _jpeg_with_exif(tmp_path / "a.jpg", f35=28)
    assert exif_focal_px(p) == pytest.approx(28 / 36 * 400)
    cam, src = resolve_camera(400, 300, image=p)
    assert src == "exif" and cam.fx == pytest.approx(28 / 36 * 400) and cam.cx == 200


def test_exif_focal_plane_resolution(tmp_path):
    p = _jpeg_with_exif(tmp_path / "b.jpg", f_mm=4.0, xres=250.0, unit=4)  # 250 px per mm
    assert exif_focal_px(p) == pytest.approx(1000.0)


def test_policy_order(tmp_path):
    p = _jpeg_with_exif(tmp_path / "c.jpg", f35=50)
    assert resolve_camera(400, 300, focal=700, image=p)[0].fx == 700
    assert resolve_camera(400, 300, fov=90, image=p)[0].fx == pytest.approx(200)
    cam, src = resolve_camera(400, 300, intrinsics="500,510,190,140", image=p)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, src) == (500, 510, 190, 140, "user")
    plain = tmp_path / "d.png"
    Image.new("RGB", (400, 300)).save(plain)
    cam, src = resolve_camera(400, 300, image=plain)
    assert src == "default" and cam.fov_deg == pytest.approx(DEFAULT_FOV_DEG)
    with pytest.raises(ConfigError):
        resolve_camera(400, 300, focal=500, fov=60)
    with pytest.raises(ConfigError):
        resolve_camera(400, 300, intrinsics="1,2,3")
    with pytest.raises(ConfigError):
        resolve_camera(400, 300, focal=-5)


def test_projection_matches_kornia():
    cam = Camera(800.0, 780.0, 310.0, 250.0, 640, 480)
    pts = torch.tensor([[[0.3, -0.2, 3.0], [-1.0, 0.5, 6.0]]])
    K = cam.K_tensor()
    ours = project_points(pts, K)
    theirs = kornia.geometry.camera.project_points(pts, K[None])
    assert torch.allclose(ours, theirs, atol=1e-4)
    # and OpenCV's
    import cv2
    uv, _ = cv2.projectPoints(pts[0].numpy().astype(np.float64), np.zeros(3), np.zeros(3), cam.K(), None)
    assert np.allclose(uv[:, 0], ours[0].numpy(), atol=1e-3)


def test_projection_gradcheck():
    K = torch.tensor([[500.0, 0, 100], [0, 520, 90], [0, 0, 1]], dtype=torch.float64)
    pts = torch.tensor([[[0.1, 0.2, 2.0], [-0.3, 0.1, 4.0]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: project_points(p, K), (pts,))


def test_fov_roundtrip():
    cam = Camera.from_fov(1920, 1080, 60.0)
    assert cam.fov_deg == pytest.approx(60.0)
    assert cam.fx == pytest.approx(960 / math.tan(math.radians(30)))
