"""Upright similarity alignment: a turn about +y, a scale and a shift recovered exactly."""

import math

import numpy as np

from smplify.register.init_icp import similarity_icp, yaw_similarity


def _yaw(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_yaw_similarity_recovers_turn_scale_shift():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(2, 200, 3))
    R_true = np.stack([_yaw(2.5), _yaw(-1.0)])
    dst = 1.3 * np.einsum("hij,hpj->hpi", R_true, src) + np.array([[0.2, -0.1, 0.5], [1.0, 0.0, 0.0]])[:, None]
    R, t, s = yaw_similarity(src, dst, np.ones((2, 200)))
    np.testing.assert_allclose(R, R_true, atol=1e-9)
    np.testing.assert_allclose(s, [1.3, 1.3], atol=1e-9)
    np.testing.assert_allclose(t, [[0.2, -0.1, 0.5], [1.0, 0.0, 0.0]], atol=1e-9)


def test_upright_icp_never_tips_the_model():
    rng = np.random.default_rng(1)
    model = rng.normal(size=(300, 3)) * [0.2, 0.8, 0.1]   # a tall, flat "body"
    scan = model @ _yaw(0.4).T @ np.array([[1, 0, 0], [0, 0.96, -0.28], [0, 0.28, 0.96]]).T  # turned and tipped
    R, _, _, _ = similarity_icp(model, np.zeros_like(model), scan, _yaw(0.0)[None], upright=True)
    np.testing.assert_allclose(R[0][:, 1], [0, 1, 0], atol=1e-9)   # +y stays +y
    np.testing.assert_allclose(R[0][1], [0, 1, 0], atol=1e-9)
