"""Triangulation of named 2D points from virtual views: one view read wrong must not spoil the
others, and a view with left and right swapped must be relabelled."""

import numpy as np

from smplify.camera import Camera
from smplify.register.render_mesh import look_at
from smplify.register.triangulate import projection_matrix, triangulate_views


def _views(n=5):
    cam = Camera.from_fov(300, 400, 40.0)
    out = []
    for k in range(n):
        a = 2 * np.pi * k / n
        eye = np.array([3 * np.sin(a), 1.0, 3 * np.cos(a)])
        out.append(projection_matrix(cam.K(), look_at(eye, np.array([0.0, 1.0, 0.0])), eye))
    return np.stack(out)


def _project(P, X):
    q = np.einsum("vij,kj->vki", P, np.hstack([X, np.ones((len(X), 1))]))
    return q[..., :2] / q[..., 2:]


def _points(rng, K=6):
    X = rng.uniform(-0.4, 0.4, (K, 3)) + np.array([0.0, 1.0, 0.0])
    flip = np.array([1, 0, 3, 2, 5, 4])      # pairs (0, 1), (2, 3), (4, 5)
    return X, flip


def test_one_wrong_view_drops_out():
    rng = np.random.default_rng(0)
    P = _views()
    X, flip = _points(rng)
    uv = _project(P, X)
    uv[0] = rng.uniform(0, 300, uv[0].shape)   # view 0 read as someone else entirely
    Xh, nv, _ = triangulate_views(P, uv, np.ones(uv.shape[:2]), flip, 16.0)
    assert np.isfinite(Xh).all()
    np.testing.assert_allclose(Xh, X, atol=1e-6)
    assert (nv == 4).all()


def test_swapped_view_relabelled():
    rng = np.random.default_rng(1)
    P = _views()
    X, flip = _points(rng)
    uv = _project(P, X)
    uv[2] = uv[2][flip]                         # view 2 labels left as right
    Xh, nv, sw = triangulate_views(P, uv, np.ones(uv.shape[:2]), flip, 16.0)
    np.testing.assert_allclose(Xh, X, atol=1e-6)
    assert sw[2] != sw[0] and (nv == 5).all()
