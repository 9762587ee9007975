"""Energy terms: Geman-McClure, reprojection in percent of person height, prior wrappers."""

import torch

from smplify.fitting.terms import geman_mcclure, l2_pose_energy, reprojection_energy


def test_geman_mcclure_quadratic_then_saturating():
    d2 = torch.tensor([1e-4, 1.0, 1e6])
    r = geman_mcclure(d2, 10.0)
    assert torch.allclose(r[0], d2[0], rtol=1e-3)
    assert r[2] < 100.0 and r[2] > 99.0


def test_reprojection_energy_scale_invariant():
    K = torch.tensor([[[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]])
    pts = torch.tensor([[[0.1, 0.2, 3.0], [-0.2, 0.4, 3.5]]])
    from smplify.camera import project_points

    tgt = project_points(pts, K) + torch.tensor([3.0, -4.0])  # 5 px off
    w = torch.ones(1, 2)
    e1 = reprojection_energy(pts, K, tgt, w, torch.tensor([100.0]), 15.0)
    # the same scene at twice the resolution: errors and the person both double
    K2 = K.clone()
    K2[:, :2] *= 2
    tgt2 = project_points(pts, K2) + torch.tensor([6.0, -8.0])
    e2 = reprojection_energy(pts, K2, tgt2, w, torch.tensor([200.0]), 15.0)
    assert torch.allclose(e1, e2, rtol=1e-5)
    assert torch.allclose(e1, geman_mcclure(torch.tensor(25.0), 15.0) * 2, rtol=1e-4)  # 5 % of height


def test_terms_gradcheck():
    K = torch.tensor([[[400.0, 0, 200], [0, 410, 150], [0, 0, 1]]], dtype=torch.float64)
    pts = torch.tensor([[[0.1, 0.2, 3.0], [-0.2, 0.4, 3.5], [0.0, -0.5, 2.5]]], dtype=torch.float64,
                       requires_grad=True)
    tgt = torch.tensor([[[210.0, 180.0], [170.0, 190.0], [205.0, 60.0]]], dtype=torch.float64)
    w = torch.tensor([[1.0, 0.5, 0.0]], dtype=torch.float64)
    s = torch.tensor([120.0], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda p: reprojection_energy(p, K, tgt, w, s, 15.0), (pts,))
    pose = torch.randn(2, 30, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(l2_pose_energy, (pose,))
