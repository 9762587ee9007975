"""Several frames into one appearance: more of the body seen, and each point from its best view."""

from __future__ import annotations

import numpy as np
import pytest

from smplify.appearance.combine import combine_appearances, video_appearance
from smplify.appearance.extract import extract_appearance
from smplify.appearance.options import AppearanceOptions
from smplify.errors import ShapeError
from smplify.render.software_renderer import SoftwareRenderer
from appearance_synth import CAM, anny, photo, posed_vertices, truth_texture

SW = SoftwareRenderer()
OPTS = AppearanceOptions(texture=True, vertex_colors=True, texture_size=256)


@pytest.fixture(scope="module")
def frames():
    body = anny()
    truth = truth_texture(256)
    out = []
    for yaw in (0.0, np.pi, 1.0):
        v = posed_vertices(body, yaw)
        img, mask = photo(body, v, truth)
        out.append((img, [v], 0, CAM, mask))
    return body, truth, out


def test_front_and_back_frames_cover_more_than_either(frames):
    body, truth, fr = frames
    f = body.faces.numpy()
    parts = [extract_appearance(img, v, f, cam, body=body, options=OPTS, renderer=SW, masks=[m])[0]
             for img, v, _, cam, m in fr[:2]]
    both = combine_appearances(parts, f)
    seen = [p.texture.weight > 0 for p in parts]
    assert (both.texture.weight > 0).sum() > 1.6 * max(s.sum() for s in seen)
    err = np.abs(both.texture.image[both.texture.weight > 0.5].astype(int) - truth[both.texture.weight > 0.5]).mean()
    assert err < 4.0
    assert (both.vertex.weight > 0).mean() > 1.3 * max((p.vertex.weight > 0).mean() for p in parts)


def test_each_point_takes_its_most_frontal_view(frames):
    """Frame 3 sees the same texels as frame 1 at another angle; where we corrupt frame 3's
    texture, the combination follows whichever frame saw each texel more head-on."""
    body, truth, fr = frames
    f = body.faces.numpy()
    a, c = (extract_appearance(img, v, f, cam, body=body, options=OPTS, renderer=SW, masks=[m])[0]
            for img, v, _, cam, m in (fr[0], fr[2]))
    from smplify.appearance.extract import PersonAppearance
    from smplify.appearance.texture_map import TextureMap

    bad = TextureMap(np.full_like(c.texture.image, 255), c.texture.weight, c.texture.layout)
    mix = combine_appearances([a, PersonAppearance(c.vertex, bad)], f).texture.image.astype(int)
    wa, wc = a.texture.weight, c.texture.weight
    a_better = (wa > 0) & (wc > 0) & (wa ** 4 > 20 * wc ** 4)
    c_better = (wa > 0) & (wc > 0) & (wc ** 4 > 20 * wa ** 4)
    assert a_better.sum() > 100 and c_better.sum() > 100
    assert np.abs(mix[a_better] - a.texture.image[a_better].astype(int)).mean() < 4
    assert (mix[c_better] > 240).mean() > 0.95


def test_video_appearance_is_the_combination(frames):
    body, truth, fr = frames
    app = video_appearance([x[:4] for x in fr[:2]], body.faces.numpy(), body=body, options=OPTS, renderer=SW,
                           masks=[x[4] for x in fr[:2]])
    parts = [extract_appearance(*x[:2], body.faces.numpy(), x[3], body=body, options=OPTS, renderer=SW,
                                masks=[x[4]])[0] for x in fr[:2]]
    same = combine_appearances(parts, body.faces.numpy())
    assert np.array_equal(app.texture.image, same.texture.image) and (app.texture.weight > 0).mean() > 0.4
    with pytest.raises(ShapeError):
        combine_appearances([], body.faces.numpy())
