"""``smplify.fit_image(..., clothing=True)``: each masked person carries their clothing layer, the
body result is bit-identical to the fit without it, and without masks it is one clear error."""

from pathlib import Path

import numpy as np
import pytest
import torch

import smplify
from smplify.errors import ConfigError

SKIER = Path(__file__).resolve().parents[2] / "samples" / "skier.jpg"


@pytest.fixture(scope="module")
def fits():
    return smplify.fit_image(SKIER, mask="auto"), smplify.fit_image(SKIER, clothing=True)


def test_the_body_result_is_the_same_with_clothing(fits):
    plain, dressed = fits
    assert plain.people[0].clothing is None
    assert len(plain.people) == len(dressed.people)
    for a, b in zip(plain.people, dressed.people):
        for k, v in a.params().items():
            assert np.array_equal(v, b.params()[k]), k
        assert np.array_equal(a.keypoints3d, b.keypoints3d)
    a, b = plain.to_dict(), dressed.to_dict()
    a.pop("timings"), b.pop("timings")
    assert a == b                                     # result.json carries no layer


def test_the_layer_has_the_documented_shapes_and_reposes(fits):
    from smplify.body.registry import load_body_model
    from smplify.fitting.clothing import clothed_vertices

    _, dressed = fits
    body = load_body_model(dressed.body_model)
    p = dressed.people[0]
    c = p.clothing
    V = body.num_vertices
    assert c.offsets.shape == (V, 3) and c.normal_offsets.shape == (V,) and c.vertices.shape == (V, 3)
    assert c.vertices.dtype == np.float32 and c.seconds > 0
    params = {k: torch.as_tensor(v)[None] for k, v in p.params().items()}
    with torch.no_grad():
        bare = body(**params, vertices=True).vertices[0].numpy()
    moved = np.linalg.norm(c.vertices - bare, axis=1)
    assert 0.005 < moved.max() < 0.2                  # metres: the layer dresses, it does not explode
    again = clothed_vertices(body, params, torch.as_tensor(c.offsets)).numpy()
    assert np.abs(again - c.vertices).max() < 1e-4    # camera frame, re-posed from the rest offsets


def test_clothing_without_masks_is_a_config_error():
    from smplify.keypoints import Keypoints2D

    kp = Keypoints2D("coco17", np.full((17, 2), 100.0, np.float32), np.ones(17, np.float32))
    img = np.full((200, 200, 3), 128, np.uint8)
    with pytest.raises(ConfigError, match="mask"):
        smplify.fit_image(img, keypoints=[kp], clothing=True)
