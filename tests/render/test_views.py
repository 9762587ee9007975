"""The pictures: overlay compositing, the side view's geometry, keypoints view, report sheet.

Set SMPLIFY_DUMP_IMAGES=DIR to keep the pictures these tests draw.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

from smplify.camera import Camera
from smplify.fitting.result import FitQuality, PersonFit
from smplify.keypoints import Keypoints2D, get_layout
from smplify.render.colors import PALETTE, parse_color, person_color
from smplify.render.scene import RenderScene, SceneMesh, group_up, side_view_scene, side_view_transform
from smplify.render.software_renderer import SoftwareRenderer
from smplify.render.view_options import ViewOptions
from smplify.render.views import (draw_keypoints, make_report, person_meshes, render_overlay, render_side,
                                  report_caption)

SW = SoftwareRenderer()
OPT = ViewOptions(renderer="software")
CAM = Camera.from_fov(320, 240)


def dump(name: str, img: np.ndarray) -> None:
    d = os.environ.get("SMPLIFY_DUMP_IMAGES")
    if d:
        Path(d).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(Path(d) / name), img)


def sphere(center, r=0.3, color=(0.35, 0.66, 0.9)):
    s = trimesh.creation.icosphere(subdivisions=3, radius=r)
    return SceneMesh(s.vertices + np.asarray(center), s.faces, color)


def column(x, z, color):
    """A standing box 1.7 m tall, 0.4 m wide, feet at y = +0.85 (OpenCV: y down)."""
    b = trimesh.creation.box(extents=[0.4, 1.7, 0.3])
    return SceneMesh(b.vertices + [x, 0.0, z], b.faces, color)


def test_overlay_composites_only_where_meshes_are():
    img = np.full((240, 320, 3), 50, np.uint8)
    img[:, :10] = 200
    out = render_overlay(img, [sphere([0, 0, 3.0])], CAM, OPT, renderer=SW)
    dump("overlay_sphere.png", out)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert (out[:, :10] == 200).all() and (out[:20] == img[:20]).all()  # background untouched
    centre = out[120, 160].astype(int)
    assert (np.abs(centre - 50) > 20).any()  # tinted by the mesh
    opaque = render_overlay(img, [sphere([0, 0, 3.0])], CAM, ViewOptions(renderer="software", alpha=1.0), renderer=SW)
    assert opaque[120, 160, 0] > opaque[120, 160, 2]  # BGR: the blue mesh colour, image gone
    half = render_overlay(img, [sphere([0, 0, 3.0])], CAM, ViewOptions(renderer="software", scale=0.5), renderer=SW)
    assert half.shape == (120, 160, 3)
    capped = render_overlay(img, [sphere([0, 0, 3.0])], CAM, ViewOptions(renderer="software", max_side=200),
                            renderer=SW)
    assert capped.shape == (150, 200, 3)
    assert (render_overlay(img, [], CAM, OPT) == img).all()


def test_views_take_any_options_with_the_same_attributes():
    """The output layer's options (which add files to write) draw the same pictures."""
    from smplify.io.options import OutputOptions

    img = np.full((240, 320, 3), 50, np.uint8)
    mine = ViewOptions(renderer="software", alpha=0.4, scale=0.5, colors=((1.0, 0.0, 0.0),))
    theirs = OutputOptions(renderer="software", alpha=0.4, scale=0.5, colors=((1.0, 0.0, 0.0),), views=())
    assert ViewOptions.of(theirs) == mine and ViewOptions.of(None) == ViewOptions()
    a = render_overlay(img, [sphere([0, 0, 3.0])], CAM, mine, renderer=SW)
    assert a.shape == (120, 160, 3) and (a == render_overlay(img, [sphere([0, 0, 3.0])], CAM, theirs, renderer=SW)).all()
    with pytest.raises(Exception, match="alpha"):
        ViewOptions(alpha=0.0)


def test_overlay_occlusion_between_people():
    near, far = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    out = render_overlay(np.zeros((240, 320, 3), np.uint8),
                         [sphere([0.05, 0, 4.0], 0.4, far), sphere([0, 0, 3.0], 0.3, near)], CAM,
                         ViewOptions(renderer="software", alpha=1.0), renderer=SW)
    b, g, r = out[120, 160].astype(int)
    assert r > 2 * g  # the nearer (red) person in front, whichever order they came in


def test_side_view_shows_depth():
    """Two people on one line of sight (overlapping in the photo) separate in the side view,
    the farther one to the right."""
    red, green = (1.0, 0.2, 0.2), (0.2, 1.0, 0.2)
    people = [column(0.0, 3.0, red), column(0.05, 5.0, green)]
    side = render_side(people, CAM, OPT, renderer=SW)
    dump("side_columns.png", side)
    hsv_r = (side[..., 2].astype(int) - side[..., 1] > 80)
    hsv_g = (side[..., 1].astype(int) - side[..., 2] > 80)
    assert hsv_r.any() and hsv_g.any()
    xr = np.nonzero(hsv_r)[1].mean()
    xg = np.nonzero(hsv_g)[1].mean()
    assert xg - xr > 30
    # Upright: the columns stay taller than wide.
    ys, xs = np.nonzero(hsv_r)
    assert np.ptp(ys) > 2 * np.ptp(xs)


def test_side_view_transform_is_a_rotation_about_the_group():
    scene = RenderScene((column(-0.5, 3.0, PALETTE[0]), column(0.5, 3.4, PALETTE[1])), CAM)
    A, c, d = side_view_transform(scene)
    assert np.allclose(A @ A.T, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(A), 1.0)
    side = side_view_scene(scene)
    # Distances within the group are kept; depth (z) became the side picture's x.
    v0, v1 = scene.meshes[0].vertices, side.meshes[0].vertices
    assert np.allclose(np.linalg.norm(v0[0] - v0[5]), np.linalg.norm(v1[0] - v1[5]), atol=1e-5)
    dz = scene.meshes[1].vertices[:, 2].mean() - scene.meshes[0].vertices[:, 2].mean()
    dx = side.meshes[1].vertices[:, 0].mean() - side.meshes[0].vertices[:, 0].mean()
    assert np.isclose(dx, dz, atol=0.05)
    # Everything ends up in front of the side camera, inside the picture.
    for m in side.meshes:
        z = m.vertices[:, 2]
        u = CAM.fx * m.vertices[:, 0] / z + CAM.width / 2
        assert (z > 0).all() and (u > 0).all() and (u < CAM.width).all()


def test_group_up_falls_back_to_image_up():
    assert np.allclose(group_up(None), [0, -1, 0])
    tilted = group_up([np.array([0.0, -1.0, 0.3])])
    assert tilted[1] < -0.9 and tilted[2] > 0.1
    assert np.allclose(group_up([np.array([1.0, 0.0, 0.0])]), [0, -1, 0])  # lying down


def _person(ok: bool, track_id=None, dx: float = 0.0) -> PersonFit:
    lay = get_layout("coco17")
    xy = np.stack([np.linspace(100, 200, len(lay)) + dx, np.linspace(50, 200, len(lay))], 1).astype(np.float32)
    kp = Keypoints2D("coco17", xy, np.full(len(lay), 0.9, np.float32))
    q = FitQuality(1.0, 3.25, 0.01, 17)
    if not ok:
        return PersonFit(False, kp, FitQuality(float("nan"), float("nan"), float("nan"), 0, (), ("few keypoints",)))
    return PersonFit(True, kp, q, keypoints3d_valid=np.ones(len(lay), bool), keypoints2d_fit=xy + 6.0,
                     global_orient=np.array([np.pi, 0, 0], np.float32), track_id=track_id)


def test_keypoints_view_and_report():
    img = np.full((240, 320, 3), 120, np.uint8)
    people = [_person(True), _person(False, dx=-80)]
    kp = draw_keypoints(img, people, CAM, OPT)
    dump("keypoints.png", kp)
    assert max(kp.shape[:2]) == 1000  # small images are enlarged so the points have room
    s = kp.shape[1] / 320
    colr = np.array(person_color(0)[::-1]) * 255  # BGR
    fit_px = kp[int(round((200 + 6) * s)), int(round((200 + 6) * s))].astype(float)
    assert np.abs(fit_px - colr).max() < 40  # a reprojected point in the person's colour
    det_px = kp[int(round(200 * s)), int(round(200 * s))]
    assert (det_px > 230).all()  # a detected point in white
    ov = render_overlay(img, [sphere([0, 0, 3.0])], CAM, OPT, renderer=SW)
    side = render_side([sphere([0, 0, 3.0])], CAM, OPT, renderer=SW)
    cap = report_caption("photo.jpg", people)
    assert cap.startswith("photo.jpg") and "1 of 2 people fitted" in cap and "3.2 px" in cap
    sheet = make_report([ov, side, kp], cap)
    dump("report.png", sheet)
    assert sheet.shape[0] > 240 and sheet.shape[1] >= 3 * 320
    with pytest.raises(Exception):
        make_report([], "x")


def test_colours():
    assert person_color(3) == PALETTE[3] and person_color(len(PALETTE) + 1) == PALETTE[1]
    assert parse_color("coral") == PALETTE[1] and parse_color("255,0,0") == (1.0, 0.0, 0.0)
    ms = person_meshes([_person(True, track_id=5), _person(True)], [np.zeros((3, 3))] * 2, np.array([[0, 1, 2]]),
                       indices=[0, 2])
    assert ms[0].color == PALETTE[5] and ms[1].color == PALETTE[2]
