"""The scan energies, the SMPL+D regularisers and the sequence term: values that could break."""

import numpy as np
import pytest
import torch
import trimesh

from smplify.fitting.offset_terms import coupling_energy, laplacian_energy, uniform_laplacian
from smplify.fitting.terms.model_to_scan import model_to_scan_energy, nearest_samples
from smplify.fitting.terms.scan_landmarks import landmark_energy
from smplify.fitting.terms.scan_to_model import scan_to_model_energy


def test_scan_energies_zero_on_the_surface_and_robust_far_away():
    d2 = torch.zeros(2, 100)
    assert torch.allclose(scan_to_model_energy(d2, 1.0), torch.zeros(2))
    near = scan_to_model_energy(torch.full((1, 100), 0.001 ** 2), 2.0)      # 1 mm
    far = scan_to_model_energy(torch.full((1, 100), 1.0), 2.0)              # 1 m: saturates at sigma^2
    assert near.item() == pytest.approx(1.0, rel=0.01) and far.item() == pytest.approx(400.0, rel=0.002)
    w = torch.zeros(100)
    w[:10] = 1.0
    d2 = torch.full((1, 100), 1.0)
    d2[0, :10] = 0.0
    assert scan_to_model_energy(d2, 2.0, w).item() == 0.0      # weights: only the first 10 count


def test_model_to_scan_point_to_plane_slides():
    p = torch.zeros(1, 1, 3)
    t = torch.tensor([[[0.01, 0.0, 0.0]]])          # 1 cm along the surface
    n = torch.tensor([[[0.0, 0.0, 1.0]]])
    plane = model_to_scan_energy(p, t, 5.0, normals=n, tangential=0.0)
    point = model_to_scan_energy(p, t, 5.0)
    assert plane.item() == 0.0 and point.item() > 0.5


def test_nearest_samples_skip_unseen_points_without_changing_the_energy():
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    dense = rng.normal(size=(500, 3)).astype(np.float32)
    normals = rng.normal(size=(500, 3)).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    pts = rng.normal(size=(60, 3)).astype(np.float32)
    w = (rng.random(60) < 0.5).astype(np.float32)
    tree = cKDTree(dense)
    tg, nm = nearest_samples(tree, dense, normals, pts, w)
    j = tree.query(pts)[1]
    on = w > 0
    assert np.array_equal(tg[on], dense[j][on]) and np.array_equal(nm[on], normals[j][on])
    assert np.array_equal(tg[~on], pts[~on]) and not nm[~on].any()     # unseen: not searched
    t = lambda a: torch.from_numpy(a)[None]
    x = t(pts).requires_grad_()
    e_all = model_to_scan_energy(x, t(dense[j]), 2.0, t(w), t(normals[j]), inside_weight=0.3)
    g_all, = torch.autograd.grad(e_all.sum(), x)
    e = model_to_scan_energy(x, t(tg), 2.0, t(w), t(nm), inside_weight=0.3)
    g, = torch.autograd.grad(e.sum(), x)
    assert torch.equal(e, e_all) and torch.equal(g, g_all)
    tg1, _ = nearest_samples(tree, dense, normals, pts, np.ones(60, np.float32))
    assert np.array_equal(tg1, dense[j])


def test_landmarks_weighted():
    kp = torch.zeros(1, 3, 3)
    tg = torch.tensor([[0.0, 0, 0], [0.1, 0, 0], [1.0, 0, 0]])
    e = landmark_energy(kp, tg, torch.tensor([1.0, 1.0, 0.0]), 5.0)
    assert 0 < e.item() < 25.0


def test_laplacian_zero_for_constant_offsets_and_coupling_counts_them():
    m = trimesh.creation.icosphere(2)
    L = uniform_laplacian(m.faces, len(m.vertices))
    const = torch.full((1, len(m.vertices), 3), 0.01)
    assert laplacian_energy(const, L).item() < 1e-8
    assert abs(coupling_energy(const).item() - 3.0) < 1e-4      # |(1,1,1) cm|^2
    rough = torch.zeros_like(const)
    rough[0, ::2] = 0.01
    assert laplacian_energy(rough, L).item() > 0.1


def test_laplacian_gradient_is_two_lt_l_d():
    # L = I - A / deg is not symmetric, so a backward through L instead of L^T is wrong
    m = trimesh.creation.cone(0.3, 0.8, sections=9)           # uneven degrees
    V = len(m.vertices)
    L = uniform_laplacian(m.faces, V)
    d = (0.01 * torch.randn(2, V, 3, generator=torch.Generator().manual_seed(0))).requires_grad_(True)
    g, = torch.autograd.grad(laplacian_energy(d, L).sum(), d)
    Ld = np.stack([L @ d[b].detach().numpy() for b in range(2)])
    want = np.stack([2 * (L.T @ Ld[b]) for b in range(2)]) * 1e4 / V
    assert np.allclose(g.numpy(), want, rtol=1e-4, atol=1e-6)



def test_scan_to_fit_mm_is_the_exact_point_to_surface_distance():
    from smplify.register.metrics import scan_to_fit_mm

    h = np.array([0.2, 0.5, 0.1])                 # a box's half extents, metres
    box = trimesh.creation.box(extents=2 * h)
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.6, 0.6, size=(600, 3))
    q = np.abs(pts) - h
    want = np.where((q > 0).any(1), np.linalg.norm(np.maximum(q, 0), axis=1), -q.max(1)) * 1000.0
    shift = np.array([0.3, 1.0, -0.4])            # away from the origin, as a scan in metres
    got = scan_to_fit_mm(pts + shift, box.vertices + shift, box.faces)
    assert np.abs(got - want).max() < 0.01        # mm
