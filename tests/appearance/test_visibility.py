"""Visibility from the depth pass, on a scene where the truth is known analytically: a sphere
partly hiding another one, both seen by a pinhole camera at the origin."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from smplify.appearance.visibility import MIN_COS, depth_pass, point_visibility, project
from smplify.camera import Camera
from smplify.render.scene import vertex_normals
from smplify.render.software_renderer import SoftwareRenderer

CAM = Camera.from_fov(400, 300, 50.0)
FRONT_C, FRONT_R = np.array([0.12, 0.0, 2.5]), 0.35
BACK_C, BACK_R = np.array([-0.15, 0.05, 3.4]), 0.6


def sphere(c, r):
    s = trimesh.creation.icosphere(subdivisions=5, radius=r)
    return (s.vertices + c).astype(np.float32), s.faces


def hits_sphere(p: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    """Does the segment from the camera (origin) to each point ``p`` pass through the sphere?"""
    d = p / np.linalg.norm(p, axis=1, keepdims=True)
    t = d @ c
    closest = np.linalg.norm(np.outer(t, np.ones(3)) * d - c, axis=1)
    return (closest < r) & (t > 0) & (t < np.linalg.norm(p, axis=1))


@pytest.fixture(scope="module")
def scene():
    (vf, ff), (vb, fb) = sphere(FRONT_C, FRONT_R), sphere(BACK_C, BACK_R)
    assert np.array_equal(ff, fb)
    dp = depth_pass([vf, vb], ff, CAM, SoftwareRenderer())
    return vf, vb, ff, dp


def analytic(v, c, r, occluder=None):
    n = (v - c) / r
    cos = -(n * v).sum(1) / np.linalg.norm(v, axis=1)
    hidden = hits_sphere(v.astype(np.float64), *occluder) if occluder else np.zeros(len(v), bool)
    return cos, (cos > MIN_COS) & ~hidden


def test_visibility_matches_the_analytic_truth(scene):
    vf, vb, f, dp = scene
    for person, v, c, r, occ in ((0, vf, FRONT_C, FRONT_R, None), (1, vb, BACK_C, BACK_R, (FRONT_C, FRONT_R))):
        w = point_visibility(v, vertex_normals(v, f), project(v, CAM), person, dp, skip_edges=False)
        cos, truth = analytic(v.astype(np.float64), c, r, occ)
        clear = np.abs(cos - MIN_COS) > 0.05     # leave out the points right at the grazing limit
        if occ:  # ... and those whose line of sight grazes the occluder's outline
            d = v / np.linalg.norm(v, axis=1, keepdims=True)
            t = d @ occ[0]
            clear &= np.abs(np.linalg.norm(t[:, None] * d - occ[0], axis=1) - occ[1]) > 0.02
        agree = ((w > 0) == truth)[clear].mean()
        assert agree > 0.99, f"person {person}: visibility agrees with the truth on {agree:.3f} of points"
        assert np.allclose(w[(w > 0)], cos[(w > 0)], atol=0.02)   # the weight is the viewing cosine
    hidden = analytic(vb.astype(np.float64), BACK_C, BACK_R, (FRONT_C, FRONT_R))[1]
    assert (~hidden & (analytic(vb.astype(np.float64), BACK_C, BACK_R)[1])).sum() > 500  # occlusion was tested


def test_a_smaller_depth_pass_sees_the_same(scene):
    vf, vb, f, _ = scene
    small = depth_pass([vf, vb], f, CAM, SoftwareRenderer(), max_side=200)
    assert small.scale == 0.5 and small.depth.shape == (150, 200)
    full = depth_pass([vf, vb], f, CAM, SoftwareRenderer())
    n = vertex_normals(vb, f)
    a = point_visibility(vb, n, project(vb, CAM), 1, full, skip_edges=False) > 0
    b = point_visibility(vb, n, project(vb, CAM), 1, small, skip_edges=False) > 0
    assert (a == b).mean() > 0.97


def test_outline_pixels_are_skipped_without_a_mask(scene):
    """Along every silhouette outline (the sphere's rim, and where the front sphere crosses the
    back one) a fit's pixels are as often background as body: they are not sampled."""
    vf, vb, f, dp = scene
    n = vertex_normals(vb, f)
    xy = project(vb, CAM)
    keep = point_visibility(vb, n, xy, 1, dp, skip_edges=False) > 0
    inner = point_visibility(vb, n, xy, 1, dp) > 0
    assert (inner <= keep).all() and inner.sum() < keep.sum()
    dropped = keep & ~inner
    d = xy[dropped] - project(BACK_C[None].astype(np.float32), CAM)[0]
    rim = CAM.fx * BACK_R / np.linalg.norm(BACK_C)                 # the back sphere's outline, px
    near_rim = np.abs(np.linalg.norm(d, axis=1) - rim) < 4
    xf = project(FRONT_C[None].astype(np.float32), CAM)[0]
    near_front = np.abs(np.linalg.norm(xy[dropped] - xf, axis=1) - CAM.fx * FRONT_R / np.linalg.norm(FRONT_C)) < 5
    assert (near_rim | near_front).mean() > 0.95
