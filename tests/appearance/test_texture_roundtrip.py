"""Texture round trip on a scene whose colours are known: photograph a body painted with a known
texture, make the texture back from the photo, render it with the same camera, compare."""

from __future__ import annotations

import numpy as np
import pytest

from smplify.appearance.extract import extract_appearance
from smplify.appearance.options import AppearanceOptions
from smplify.appearance.body_uv import body_uv_layout
from smplify.render.scene import RenderScene, SceneMesh
from smplify.render.software_renderer import SoftwareRenderer
from appearance_synth import CAM, anny, photo, posed_vertices, truth_texture

SW = SoftwareRenderer()


@pytest.fixture(scope="module")
def scene():
    body = anny()
    v = posed_vertices(body)
    truth = truth_texture(512)
    img, mask = photo(body, v, truth)
    apps = extract_appearance(img, [v], body.faces.numpy(), CAM, body=body, renderer=SW, masks=[mask],
                              options=AppearanceOptions(texture=True, vertex_colors=True, texture_size=512))
    return body, v, truth, img, mask, apps[0]


def rerender(body, v, texture):
    s = body_uv_layout(body).split()
    return SW.render(RenderScene((SceneMesh(v[s.vertex], s.faces, uv=s.uv, texture=texture),), CAM, ambient=1.0))


def test_render_of_the_extracted_texture_reproduces_the_photo(scene):
    body, v, truth, img, mask, app = scene
    out = rerender(body, v, app.texture.image)
    m = mask & out.mask
    assert m.sum() > 0.95 * mask.sum()
    err = np.abs(out.color[m] * 255 - img[m][:, ::-1].astype(np.float32)).mean()
    assert err < 2.5, f"mean colour error {err:.2f} of 255 inside the mask"


def test_seen_texels_hold_the_true_texture(scene):
    body, v, truth, img, mask, app = scene
    seen = app.texture.weight > 0.5           # seen head-on enough that one texel is one pixel or less
    assert 0.12 < seen.mean() < 0.5           # the front half of the body's share of the atlas
    err = np.abs(app.texture.image[seen].astype(int) - truth[seen].astype(int)).mean()
    assert err < 4.0, f"seen texels differ from the truth by {err:.1f} of 255"


def test_unseen_side_is_filled_without_background(scene):
    body, v, truth, img, mask, app = scene
    tex = app.texture.image.reshape(-1, 3).astype(int)
    covered = np.zeros(tex.shape[0], bool)
    from smplify.appearance.texel_map import texel_map

    covered[texel_map(body_uv_layout(body), 512).flat] = True
    unseen = covered & (app.texture.weight.ravel() == 0)
    assert unseen.mean() > 0.2
    green = (tex[:, 1] > 120) & (tex[:, 0] < 90)   # the background's colour
    assert green[covered].mean() < 0.01


def test_vertex_colors_match_the_photo(scene):
    body, v, truth, img, mask, app = scene
    out = SW.render(RenderScene((SceneMesh(v, body.faces.numpy(), vertex_colors=app.vertex.colors / 255.0),),
                                CAM, ambient=1.0))
    m = mask & out.mask
    err = np.abs(out.color[m] * 255 - img[m][:, ::-1].astype(np.float32)).mean()
    assert err < 20.0  # one colour per vertex: the checker's edges blur
    assert (app.vertex.weight > 0).mean() > 0.3 and (app.vertex.weight == 0).mean() > 0.3


def test_bad_inputs_say_what_is_wrong(scene):
    from smplify.errors import ShapeError

    body, v, truth, img, mask, app = scene
    f = body.faces.numpy()
    with pytest.raises(ShapeError, match="mask of person 0"):
        extract_appearance(img, [v], f, CAM, body=body, renderer=SW, masks=[mask[:-1]])
    with pytest.raises(ShapeError, match="camera is 320x400"):
        extract_appearance(img[:-1], [v], f, CAM, body=body, renderer=SW)
    with pytest.raises(ShapeError, match="uint8 BGR"):
        extract_appearance(img.astype(np.float32), [v], f, CAM, body=body, renderer=SW)
