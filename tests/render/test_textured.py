"""Textured and vertex-coloured meshes in both renderers: orientation of the texture, unlit
drawing that shows colours unchanged, and the two renderers agreeing."""

from __future__ import annotations

import numpy as np
import pytest

from smplify.camera import Camera
from smplify.errors import ShapeError
from smplify.render import gl_backend
from smplify.render.renderer import get_renderer
from smplify.render.sampling import sample_image, sample_texture
from smplify.render.scene import RenderScene, SceneMesh
from smplify.render.software_renderer import SoftwareRenderer

CAM = Camera.from_fov(200, 200, 60.0)
# A quad facing the camera: top-left, top-right, bottom-right, bottom-left (OpenCV: y down).
QUAD = np.array([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0], [-0.5, 0.5, 2.0]], np.float32)
QF = np.array([[0, 2, 1], [0, 3, 2]])  # normal towards the camera (pyrender lights front faces only)
QUV = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)  # glTF: (0, 0) = the image's top-left
TL, TR, BL, BR = (200, 30, 30), (30, 200, 30), (30, 30, 200), (20, 20, 20)


def quadrants(n=64):
    t = np.zeros((n, n, 3), np.uint8)
    h = n // 2
    t[:h, :h], t[:h, h:], t[h:, :h], t[h:, h:] = TL, TR, BL, BR
    return t


def renderers():
    out = [SoftwareRenderer()]
    if gl_backend.choose_gl_platform() is not None:
        out.append(get_renderer("pyrender"))
    return out


def corners(out, inset=6):
    c = np.round(out.color * 255).astype(int)
    ys, xs = np.nonzero(out.mask)
    y0, y1, x0, x1 = ys.min() + inset, ys.max() - inset, xs.min() + inset, xs.max() - inset
    return [tuple(c[y, x]) for y, x in ((y0, x0), (y0, x1), (y1, x0), (y1, x1))]


@pytest.mark.parametrize("r", renderers(), ids=lambda r: r.name)
def test_texture_orientation_and_unlit_colours_exact(r):
    out = r.render(RenderScene((SceneMesh(QUAD, QF, uv=QUV, texture=quadrants()),), CAM, ambient=1.0))
    assert corners(out) == [TL, TR, BL, BR]


@pytest.mark.parametrize("r", renderers(), ids=lambda r: r.name)
def test_vertex_colours_unlit(r):
    one = np.tile(np.float32([0.8, 0.3, 0.1]), (4, 1))
    out = r.render(RenderScene((SceneMesh(QUAD, QF, vertex_colors=one),), CAM, ambient=1.0))
    assert (np.abs(np.round(out.color[out.mask] * 255) - [204, 77, 26]) <= 1).all()
    vc = np.array([[0.9, 0.1, 0.1], [0.1, 0.9, 0.1], [0.1, 0.1, 0.9], [0.05, 0.05, 0.05]], np.float32)
    out = r.render(RenderScene((SceneMesh(QUAD, QF, vertex_colors=vc),), CAM, ambient=1.0))
    c = corners(out, inset=0)
    assert c[0][0] > 200 and c[1][1] > 200 and c[3][2] > 200 and max(c[2]) < 40  # TL red, TR green, BR blue


def test_renderers_agree_on_vertex_colours():
    rs = renderers()
    if len(rs) < 2:
        pytest.skip("no OpenGL platform works here: " + gl_backend.last_failure())
    vc = np.array([[0.9, 0.1, 0.1], [0.1, 0.9, 0.1], [0.1, 0.1, 0.9], [0.05, 0.05, 0.05]], np.float32)
    a, b = (r.render(RenderScene((SceneMesh(QUAD, QF, vertex_colors=vc),), CAM)) for r in rs)
    both = a.mask & b.mask
    assert np.abs(a.color[both] - b.color[both]).mean() * 255 < 3.0  # pyrender adds a faint highlight


def test_renderers_agree_on_a_textured_lit_mesh():
    rs = renderers()
    if len(rs) < 2:
        pytest.skip("no OpenGL platform works here: " + gl_backend.last_failure())
    import trimesh

    s = trimesh.creation.uv_sphere(radius=0.5, count=[48, 48])
    uv = np.stack([np.arctan2(s.vertices[:, 0], s.vertices[:, 2]) / (2 * np.pi) + 0.5,
                   np.arccos(np.clip(s.vertices[:, 1] / 0.5, -1, 1)) / np.pi], 1).astype(np.float32)
    tex = np.zeros((128, 128, 3), np.uint8)
    tex[..., 0] = np.linspace(40, 230, 128)[None, :]
    tex[..., 1] = np.linspace(40, 230, 128)[:, None]
    tex[..., 2] = 120
    scene = RenderScene((SceneMesh(s.vertices + [0, 0, 2.5], s.faces, uv=uv, texture=tex),), CAM)
    a, b = (r.render(scene) for r in rs)
    both = a.mask & b.mask
    assert both.sum() > 0.97 * max(a.mask.sum(), b.mask.sum())
    assert np.abs(a.color[both] - b.color[both]).mean() * 255 < 3.0


def test_untextured_meshes_draw_as_before():
    flat = SceneMesh(QUAD, QF, (0.3, 0.6, 0.9))
    white = SceneMesh(QUAD, QF, (0.3, 0.6, 0.9), vertex_colors=np.tile([0.3, 0.6, 0.9], (4, 1)))
    a = SoftwareRenderer().render(RenderScene((flat,), CAM))
    b = SoftwareRenderer().render(RenderScene((white,), CAM))
    assert np.array_equal(a.mask, b.mask) and np.abs(a.color - b.color).max() < 0.02


def test_scene_mesh_checks_its_appearance():
    with pytest.raises(ShapeError, match="both uv and texture"):
        SceneMesh(QUAD, QF, uv=QUV)
    with pytest.raises(ShapeError, match="uint8"):
        SceneMesh(QUAD, QF, uv=QUV, texture=np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ShapeError, match="vertex colours"):
        SceneMesh(QUAD, QF, vertex_colors=np.zeros((3, 3)))


def test_sampling_conventions():
    img = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    assert np.array_equal(sample_image(img, np.array([[2.5, 1.5]])), img[1:2, 2].astype(np.float32))
    mid = sample_image(img, np.array([[3.0, 1.5]]))[0]
    assert np.abs(mid - (img[1, 2].astype(float) + img[1, 3]) / 2).max() <= 0.5  # uint8 in, rounded out
    t = quadrants(8)
    assert np.allclose(sample_texture(t, np.array([[0.1, 0.1], [0.9, 0.1], [1.1, 0.1]])) * 255,
                       [TL, TR, TL])  # repeats past 1
