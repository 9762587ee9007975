"""Closest points on triangles: exact against trimesh, exact gradients, no NaN on degenerate triangles."""

import numpy as np
import pytest
import torch
import trimesh

from smplify.fitting.proximity import (candidate_triangles, closest_point_on_triangles, point_to_surface_d2,
                                      ring_candidates, ring_triangles, vertex_faces)


def _exact(mesh, pts):
    tri = mesh.triangles
    return np.stack([np.linalg.norm(trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), 0)) - p,
                                    axis=1).min() for p in pts])


def test_matches_trimesh_exact_distance():
    m = trimesh.creation.icosphere(3)
    pts = np.random.default_rng(0).normal(size=(300, 3)) * 1.3
    v = torch.tensor(m.vertices)[None]
    cand = torch.tensor(candidate_triangles(pts, m.vertices, m.faces, k=2))[None]
    d2, q, outside = point_to_surface_d2(torch.tensor(pts), v, torch.tensor(m.faces), cand)
    assert np.abs(np.sqrt(d2[0].numpy()) - _exact(m, pts)).max() < 1e-9
    # the closest points lie on the surface
    assert np.abs(np.linalg.norm(q[0].numpy(), axis=1) - 1).max() < 0.02
    # the side: outside exactly where the point is farther from the centre than the surface
    r = np.linalg.norm(pts, axis=1)
    clear = np.abs(r - 1) > 0.02
    assert np.array_equal(outside[0].numpy()[clear], (r > 1)[clear])


def test_distinct_candidates_keep_the_closest_triangle():
    m = trimesh.creation.icosphere(3)
    pts = np.random.default_rng(2).normal(size=(300, 3)) * 1.1
    full = candidate_triangles(pts, m.vertices, m.faces, k=3)
    narrow = candidate_triangles(pts, m.vertices, m.faces, k=3, width=16)
    assert narrow.shape == (300, 16)
    for a, b in zip(full, narrow):
        assert set(b) == set(a) or (len(set(b)) == 16 and set(b) <= set(a))
    v, f = torch.tensor(m.vertices)[None], torch.tensor(m.faces)
    d_full = point_to_surface_d2(torch.tensor(pts), v, f, torch.tensor(full)[None]).d2
    d_narrow = point_to_surface_d2(torch.tensor(pts), v, f, torch.tensor(narrow)[None]).d2
    assert torch.allclose(d_full, d_narrow)


def test_gradient_is_exact():
    m = trimesh.creation.icosphere(2)
    pts = np.random.default_rng(1).normal(size=(200, 3)) * 1.2
    f = torch.tensor(m.faces)
    v = torch.tensor(m.vertices, requires_grad=True)

    def energy(vv):
        cand = torch.tensor(candidate_triangles(pts, vv.detach().numpy(), m.faces, 2))[None]
        return point_to_surface_d2(torch.tensor(pts), vv[None], f, cand).d2.sum()

    g = torch.autograd.grad(energy(v), v)[0]
    eps = 1e-6
    for i, j in [(0, 0), (7, 1), (33, 2), (101, 0)]:
        a, b = v.detach().clone(), v.detach().clone()
        a[i, j] += eps
        b[i, j] -= eps
        fd = (energy(a) - energy(b)).item() / (2 * eps)
        assert fd == pytest.approx(g[i, j].item(), abs=1e-6)


def test_degenerate_triangles_give_edge_or_corner_points():
    z = torch.zeros(3, dtype=torch.float64)
    p = torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    assert torch.equal(closest_point_on_triangles(p, z, z, z), z)
    e1, e2 = torch.tensor([1.0, 0, 0], dtype=torch.float64), torch.tensor([2.0, 0, 0], dtype=torch.float64)
    q = closest_point_on_triangles(p, z, e1, e2)
    assert torch.allclose(q, e1)
    assert torch.isfinite(q).all()


def test_vertex_faces_lists_every_incident_triangle():
    m = trimesh.creation.icosphere(1)
    vf = vertex_faces(m.faces, len(m.vertices))
    for vi in (0, 5, 40):
        assert set(vf[vi]) == set(np.flatnonzero((m.faces == vi).any(1)))


def test_ring_candidates_find_the_exact_distance_on_a_body_like_mesh():
    # near-uniform triangles, as a body model's: an ellipsoid
    m = trimesh.creation.icosphere(4)
    m.vertices *= np.array([0.3, 0.8, 0.2])
    rng = np.random.default_rng(3)
    pts = m.sample(400, seed=4) + rng.normal(0, 0.01, (400, 3))
    table = ring_triangles(m.vertices, m.faces, 16)
    assert table.shape == (len(m.vertices), 16)
    cand = torch.tensor(ring_candidates(pts, m.vertices, table))[None]
    d2 = point_to_surface_d2(torch.tensor(pts), torch.tensor(m.vertices)[None], torch.tensor(m.faces), cand).d2
    assert np.abs(np.sqrt(d2[0].numpy()) - _exact(m, pts)).max() < 1e-6


def test_ring_triangles_are_the_two_ring_nearest_first():
    # definition by brute force: triangles touching a vertex of a triangle around v, distinct,
    # by centroid distance, ties to the lower index; an isolated vertex takes triangle 0's ring
    m = trimesh.creation.icosphere(2)
    verts = np.vstack([m.vertices, [[2.0, 0, 0]]])
    faces = np.asarray(m.faces)
    cen = verts[faces].mean(1)
    table = ring_triangles(verts, faces, 16)
    for v in (0, 7, 100, len(verts) - 1):
        around = np.flatnonzero((faces == v).any(1)) if v < len(m.vertices) else [0]
        ring = sorted({t for a in around for u in faces[a] for t in np.flatnonzero((faces == u).any(1))})
        d = np.linalg.norm(cen[ring] - verts[v], axis=1)
        want = [ring[i] for i in np.lexsort((ring, d))][:16]
        want += [want[0]] * (16 - len(want))
        assert table[v].tolist() == want


def test_candidate_search_in_blocks_finds_each_points_closest_triangle():
    # the search runs in blocks of pairs (cache-sized); a block boundary must not change the answer
    from smplify.fitting.proximity import _closest_candidate

    m = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(5)
    v = torch.tensor(m.vertices)[None].repeat(2, 1, 1)
    v[1] *= 1.2
    pts = torch.tensor(rng.normal(size=(2, 301, 3)))
    f = torch.tensor(m.faces)
    cand = torch.stack([torch.tensor(candidate_triangles(pts[b].numpy(), v[b].numpy(), m.faces, k=2, width=10))
                        for b in range(2)])
    corners = v[torch.arange(2)[:, None, None, None], f[cand]]                 # (2, N, k, 3, 3)
    q = closest_point_on_triangles(pts[:, :, None], corners[..., 0, :], corners[..., 1, :], corners[..., 2, :])
    d2 = ((q - pts[:, :, None]) ** 2).sum(-1)
    whole = _closest_candidate(pts, v, f, cand, chunk=10 ** 9)
    assert torch.equal(d2.gather(-1, whole), d2.min(-1, keepdim=True).values)
    assert torch.equal(_closest_candidate(pts, v, f, cand, chunk=7 * 2 * 10), whole)   # 7 points a block
