"""The rigid search of a registration: orientation starts, similarity ICP, the body's height.

:func:`initial_hypotheses` returns ``H`` starting parameter sets (pose: the corpus mean; shape:
the default with the height the ICP scale asks for; orientation and translation from the ICP)
for :func:`smplify.register.fit.fit_hypotheses` to optimise as one batch. Starts: ``yaw_starts``
turns about the up axis, plus the landmarks' Procrustes alignment when there are landmarks.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

from smplify.fitting.terms import mean_pose
from smplify.register.init_icp import height_for_scale, procrustes, similarity_icp, yaw_starts
from smplify.register.scan_problem import LANDMARK_LAYOUT
from smplify.render.scene import vertex_normals

__all__ = ["initial_hypotheses", "model_subset"]


def model_subset(num_vertices: int, m: int, seed: int = 0) -> torch.Tensor:
    """``(m,)`` sorted model vertex indices, a fixed random subset."""
    g = torch.Generator().manual_seed(seed)
    return torch.randperm(num_vertices, generator=g)[:min(m, num_vertices)].sort().values


def _rest_body(body, shape: torch.Tensor, pose: torch.Tensor):
    z = torch.zeros(len(shape), 3)
    with torch.no_grad():
        out = body(pose.expand(len(shape), -1, -1), shape, z, z, vertices=True, layout=LANDMARK_LAYOUT
                   if LANDMARK_LAYOUT in body.layouts else None)
    return out


def initial_hypotheses(body, points: np.ndarray, viewpoint, landmarks, yaw_n: int, icp_points: int = 1500,
                       seed: int = 0) -> tuple[dict, list[str]]:
    """``H`` starting parameter sets and their names.

    Args:
        points: ``(N, 3)`` scan samples (registration frame). viewpoint: sensor position or ``None``.
        landmarks: :class:`~smplify.register.landmarks.Landmarks` or ``None``.
    Returns:
        ``({"pose" (H, J-1, 3), "shape" (H, S), "global_orient" (H, 3), "transl" (H, 3)}, names)``.
    """
    pose0 = mean_pose(body)[None]
    shape0 = body.shape_default.float()[None]
    out = _rest_body(body, shape0, pose0)
    idx = model_subset(body.num_vertices, icp_points, seed).numpy()
    faces = body.faces.numpy()
    V0 = out.vertices[0].double().numpy()
    N0 = vertex_normals(V0.astype(np.float32), faces).astype(np.float64)
    R0 = yaw_starts(yaw_n).double().numpy()
    names = [f"yaw{int(round(360 * k / yaw_n))}" for k in range(yaw_n)]
    t0 = s0 = None
    if landmarks is not None and out.keypoints is not None:
        w = landmarks.weight * out.keypoint_valid.numpy()
        if (w > 0).sum() >= 4:
            R, t, s = procrustes(out.keypoints[0].double().numpy(), landmarks.points, w)
            R0 = np.concatenate([R[None], R0])
            names = ["landmarks"] + names
            t0 = np.concatenate([t[None], np.zeros((yaw_n, 3))])
            s0 = np.concatenate([[s], np.ones(yaw_n)])
            # the yaw starts: centroids matched, as without landmarks
            t0[1:] = points.mean(0)[None] - np.einsum("hij,j->hi", R0[1:], V0[idx].mean(0))
    R, t, s, _ = similarity_icp(V0[idx], N0[idx], points, R0, viewpoint=viewpoint, t0=t0, s0=s0)
    shapes = torch.stack([height_for_scale(body, shape0[0], float(si)) for si in s])
    # the rescaled bodies: orientation and position again, without scale
    out_h = _rest_body(body, shapes, pose0)
    R2, t2 = [], []
    for h in range(len(R)):
        Vh = out_h.vertices[h].double().numpy()
        Rh, th, _, _ = similarity_icp(Vh[idx], N0[idx], points, R[h][None], viewpoint=viewpoint, iters=5,
                                      scaling=False, t0=t[h][None])
        R2.append(Rh[0])
        t2.append(th[0])
    R2, t2 = np.stack(R2), np.stack(t2)
    root = out_h.joints[:, 0].double().numpy()
    # posed = R (X - root) + root + transl = R X + t  =>  transl = t + R root - root
    transl = t2 + np.einsum("hij,hj->hi", R2, root) - root
    H = len(R2)
    init = {"pose": pose0.expand(H, -1, -1).clone(), "shape": shapes.float(),
            "global_orient": roma.rotmat_to_rotvec(torch.as_tensor(R2)).float(),
            "transl": torch.as_tensor(transl).float()}
    return init, names
