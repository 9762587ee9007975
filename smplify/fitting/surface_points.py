"""A fixed, evenly spread subset of a body's mesh vertices, posed without skinning the whole mesh.

Terms that look at the body's surface (the silhouette) need a few hundred points on it, and
their normals, at every evaluation of a fit; skinning anny's 13,718 vertices costs about 8x a
keypoints-only forward. :func:`surface_ids` picks the subset once per model (farthest-point
sampling on the rest mesh, so the points are evenly spaced over the skin and any first ``k`` of
them are too), and :func:`posed_surface` poses it from the parameters and the forward pass of
the same evaluation:

- anny (and anny-hands-face): linear blend skinning of the subset alone, with the bone rotations
  and shape coefficients of the forward pass (``BodyOutput.skinning``; recomputed by the model's
  convention when a forward does not give them: ``G_root = R(global_orient)``,
  ``G_c = G_parent R(pose_c)``) and translations ``t_j = joint_j - G_j head_j`` from the posed
  joints, exactly as the model skins its mesh (tested against the full mesh). Normals: the rest
  mesh's (default shape), turned by each point's blended rotation;
- any other body model: its full mesh, indexed, and its normals (correct, not cheaper).
"""

from __future__ import annotations

import numpy as np
import torch

from smplify.body.tree_kinematics import TreePlan, tree_kinematics
from smplify.fitting.model_cache import per_model

__all__ = ["surface_ids", "posed_surface", "farthest_points", "vertex_normals"]


def farthest_points(points: np.ndarray, n: int, start: int = 0) -> np.ndarray:
    """``(min(n, N),)`` indices of ``points (N, 3)`` chosen by farthest-point sampling from ``start``."""
    x = np.ascontiguousarray(np.asarray(points, np.float32).T)        # (3, N): one pass per axis
    n = min(int(n), x.shape[1])
    chosen = np.empty(n, np.int64)
    d = np.full(x.shape[1], np.inf, np.float32)
    tmp, d2 = np.empty_like(d), np.empty_like(d)
    cur = start
    for i in range(n):
        chosen[i] = cur
        d2.fill(0.0)
        for a in range(3):
            np.subtract(x[a], x[a, cur], out=tmp)
            d2 += tmp * tmp
        np.minimum(d, d2, out=d)
        cur = int(d.argmax())
    return chosen


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """``(B, V, 3)`` area-weighted unit vertex normals (outward for counter-clockwise faces)."""
    v = vertices
    a, b, c = v[:, faces[:, 0]], v[:, faces[:, 1]], v[:, faces[:, 2]]
    fn = torch.linalg.cross(b - a, c - a)
    n = torch.zeros_like(v)
    for k in range(3):
        n.index_add_(1, faces[:, k], fn)
    return torch.nn.functional.normalize(n, dim=-1)


def surface_ids(body, n: int) -> torch.Tensor:
    """``(n,)`` vertex indices spread evenly over ``body``'s rest mesh (cached per model)."""
    cache = per_model(body)
    key = ("surface_ids", int(n))
    if key not in cache:
        with torch.no_grad():
            rest = body(**body.zero_params(1), vertices=True).vertices[0].double().numpy()
        used = np.zeros(len(rest), bool)
        used[body.faces.reshape(-1).numpy()] = True  # vertices of no face (helpers) are not skin
        idx = np.flatnonzero(used)
        cache[key] = torch.as_tensor(idx[farthest_points(rest[idx], n)], dtype=torch.long)
    return cache[key]


def _anny_tables(body, ids: torch.Tensor):
    cache = per_model(body)
    key = ("surface_tables", ids.numel(), int(ids.sum()))
    if key not in cache:
        S = body.blendshapes.shape[0]
        bs = body.blendshapes.view(S, -1, 3)[:, ids].reshape(S, -1).contiguous()
        with torch.no_grad():
            rest = body(**body.zero_params(1), vertices=True).vertices
            normals = vertex_normals(rest, body.faces)[0, ids].contiguous()
        cache[key] = (body.template[ids].contiguous(), bs, body.skin_weights[ids].contiguous(), normals,
                      TreePlan.from_parents(body.parents))
    return cache[key]


def posed_surface(body, params, out, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The vertices ``ids`` of the bodies posed by ``params``: positions and unit normals, both
    ``(B, N, 3)`` (metres, output frame).

    Args:
        body: the body model.
        params: ``pose (B, J-1, 3)``, ``shape (B, S)``, ``global_orient (B, 3)``, ``transl (B, 3)``.
        out: the :class:`~smplify.body.base.BodyOutput` of the same parameters (its joints, and
            its ``skinning`` when the model gives it: then nothing is computed twice).
        ids: ``(N,)`` vertex indices (:func:`surface_ids`).
    """
    from smplify.body.anny_model import AnnyBody

    if not isinstance(body, AnnyBody):
        full = body(params["pose"], params["shape"], params["global_orient"], params["transl"], vertices=True)
        return full.vertices[:, ids], vertex_normals(full.vertices, body.faces)[:, ids]
    template, bs, weights, normals, plan = _anny_tables(body, ids)
    joints, B = out.joints, out.joints.shape[0]
    if out.skinning is not None:
        G, c = out.skinning
    else:
        pose = params["pose"]
        if pose.shape[1] < body.num_pose_joints:  # anny-hands-face fitted with the body's joints only
            pose = torch.cat([pose, pose.new_zeros(B, body.num_pose_joints - pose.shape[1], 3)], 1)
        rv = torch.cat([params["global_orient"].unsqueeze(1), pose], 1)
        G, _ = tree_kinematics(rv, rv.new_zeros(rv.shape), plan)           # (B, J, 3, 3)
        c = body.shape_to_coeffs(params["shape"])
    if c.shape[0] != B:
        c = c.expand(B, -1)
    heads = body.heads + (c @ body.heads_bs).view(B, -1, 3)
    t = joints - (G @ heads.unsqueeze(-1)).squeeze(-1)
    rest = template + (c @ bs).view(B, -1, 3)
    T = torch.cat([G, t.unsqueeze(-1)], -1).reshape(B, -1, 12)
    blend = torch.einsum("vj,bjk->bvk", weights, T).view(B, -1, 3, 4)
    points = (blend[..., :3] * rest.unsqueeze(-2)).sum(-1) + blend[..., 3]
    n = torch.nn.functional.normalize((blend[..., :3] * normals.unsqueeze(-2)).sum(-1), dim=-1)
    return points, n
