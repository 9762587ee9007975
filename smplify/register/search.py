"""The search of a registration: its starting hypotheses and the order they are fitted in.

Starts (:func:`yaw_hypotheses`, :func:`landmark_hypotheses`):

- ``yaw_starts`` turns about the up axis of ``start_poses`` corpus poses (the mean pose alone
  ended facing away on arms-raised scans), each placed by upright similarity ICP
  (:mod:`smplify.register.init_icp`; the ICP's scale sets the body's height), the
  ``start_keep`` of lowest ICP residual fitted (the residual picks the pose, the fit's energy
  the facing);
- with landmarks, the corpus poses that best match them (:mod:`smplify.register.retrieval3d`)
  and the mean pose, each at its landmark alignment, then fitted to the landmarks alone
  (``RegisterConfig.landmark_stages``: no mesh, a few milliseconds an evaluation).

:func:`search` fits them through the scan stages as one batch. Landmarks that a body fits
(enough of them, within ``trust_cm``) are trusted and the yaw starts are not needed; otherwise
(a triangulation gone wrong) the yaw starts join, and the landmarks weigh less.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import roma
import torch

from smplify.fitting.problem import interleave
from smplify.fitting.terms import mean_pose, pose_inits
from smplify.register.fit import StageLog, fit_hypotheses, stage_config
from smplify.register.perturb import perturb_search
from smplify.register.init_icp import height_for_scale, procrustes, similarity_icp, yaw_starts
from smplify.register.retrieval3d import retrieve_poses
from smplify.register.scan_problem import LANDMARK_LAYOUT, scan_problem, with_round
from smplify.render.scene import vertex_normals

__all__ = ["yaw_hypotheses", "landmark_hypotheses", "search", "model_subset", "landmark_residual_cm"]


def model_subset(num_vertices: int, m: int, seed: int = 0) -> torch.Tensor:
    """``(m,)`` sorted model vertex indices, a fixed random subset."""
    g = torch.Generator().manual_seed(seed)
    return torch.randperm(num_vertices, generator=g)[:min(m, num_vertices)].sort().values


def _rest_body(body, shape: torch.Tensor, pose: torch.Tensor):
    z = torch.zeros(len(shape), 3)
    with torch.no_grad():
        return body(pose.expand(len(shape), -1, -1), shape, z, z, vertices=True,
                    layout=LANDMARK_LAYOUT if LANDMARK_LAYOUT in body.layouts else None)


def _transl(R: np.ndarray, t: np.ndarray, root: np.ndarray) -> np.ndarray:
    """``transl`` of bodies turned by ``R`` ``(H, 3, 3)`` about their ``root`` ``(H, 3)`` so
    that rest points ``X`` land at ``R X + t``: ``posed = R (X - root) + root + transl``."""
    return t + np.einsum("hij,hj->hi", R, root) - root


def _init(pose, shapes, R, transl) -> dict:
    H = len(R)
    return {"pose": pose.expand(H, -1, -1).clone() if pose.dim() == 2 else pose.clone(), "shape": shapes.float(),
            "global_orient": roma.rotmat_to_rotvec(torch.as_tensor(np.asarray(R))).float(),
            "transl": torch.as_tensor(np.asarray(transl)).float()}


def yaw_hypotheses(body, points: np.ndarray, viewpoint, yaw_n: int, icp_points: int = 1500,
                   seed: int = 0, poses: int = 1, keep: int = 0, upright: bool = True,
                   icp_iters: int = 15) -> tuple[dict, list[str]]:
    """Starts from ``poses`` corpus poses (:func:`pose_inits`: the mean, then k-means centres) at
    ``yaw_n`` turns about the up axis each, placed by similarity ICP; the ``keep`` (0 = all) of
    lowest ICP residual go on, placed again at the height their ICP scale gives.

    Args:
        points: ``(N, 3)`` scan samples (registration frame). viewpoint: sensor position or ``None``.
        upright: the ICP turns about +y only (the scan's up is known).
    Returns:
        ``({"pose" (H, J-1, 3), "shape" (H, S), "global_orient" (H, 3), "transl" (H, 3)}, names)``.
    """
    P = pose_inits(body, poses, seed) if poses > 1 else mean_pose(body)[None]
    shape0 = body.shape_default.float()[None]
    idx = model_subset(body.num_vertices, icp_points, seed).numpy()
    faces = body.faces.numpy()
    R0 = yaw_starts(yaw_n).double().numpy()
    found = []  # (rms, pose index, yaw index, R, t, s)
    for k in range(len(P)):
        V0 = _rest_body(body, shape0, P[k][None]).vertices[0].double().numpy()
        N0 = vertex_normals(V0.astype(np.float32), faces).astype(np.float64)
        R, t, s, rms = similarity_icp(V0[idx], N0[idx], points, R0, viewpoint=viewpoint, upright=upright,
                                      iters=icp_iters)
        found += [(float(rms[h]), k, h, R[h], t[h], float(s[h])) for h in range(yaw_n)]
    found.sort(key=lambda f: f[0])
    found = found[:keep] if keep else sorted(found, key=lambda f: (f[1], f[2]))
    names = [(f"pose{f[1]}_" if len(P) > 1 else "") + f"yaw{int(round(360 * f[2] / yaw_n))}" for f in found]
    shapes = torch.stack([height_for_scale(body, shape0[0], f[5]) for f in found])
    pose = torch.stack([P[f[1]] for f in found])
    out_h = _rest_body(body, shapes, pose)  # the rescaled bodies: placed again, without scale
    R2, t2 = [], []
    for h, f in enumerate(found):
        Vh = out_h.vertices[h].double().numpy()
        Nh = vertex_normals(Vh.astype(np.float32), faces).astype(np.float64)
        Rh, th, _, _ = similarity_icp(Vh[idx], Nh[idx], points, f[3][None], viewpoint=viewpoint, iters=5,
                                      scaling=False, upright=upright, t0=f[4][None])
        R2.append(Rh[0])
        t2.append(th[0])
    R2, t2 = np.stack(R2), np.stack(t2)
    return _init(pose, shapes, R2, _transl(R2, t2, out_h.joints[:, 0].double().numpy())), names


def landmark_hypotheses(body, landmarks, retrieved: int) -> tuple[dict, list[str]] | None:
    """The ``retrieved`` corpus poses closest to the landmarks and the mean pose, each with the
    height and placement of its Procrustes alignment to them; ``None`` when too few landmarks
    are on keypoints the body regresses."""
    shape0 = body.shape_default.float()
    found = retrieve_poses(body, LANDMARK_LAYOUT, torch.as_tensor(landmarks.points).float(),
                           torch.as_tensor(landmarks.weight).float(), retrieved)
    poses = [p for p, _ in found] + [mean_pose(body)]
    names = [f"corpus{i}" for i in range(len(found))] + ["landmarks"]
    P = torch.stack(poses)
    out = _rest_body(body, shape0[None].expand(len(P), -1), P)
    if out.keypoints is None:
        return None
    w = landmarks.weight * out.keypoint_valid.numpy()
    if (w > 0).sum() < 4:
        return None
    scales = [procrustes(out.keypoints[h].double().numpy(), landmarks.points, w)[2] for h in range(len(P))]
    shapes = torch.stack([height_for_scale(body, shape0, s) for s in scales])
    out = _rest_body(body, shapes, P)
    R, t = zip(*[procrustes(out.keypoints[h].double().numpy(), landmarks.points, w)[:2] for h in range(len(P))])
    R, t = np.stack(R), np.stack(t)
    return _init(P, shapes, R, _transl(R, t, out.joints[:, 0].double().numpy())), names


def landmark_residual_cm(body, params: dict, landmarks) -> float:
    """The weighted mean distance (cm) of the first body's keypoints to the landmarks."""
    with torch.no_grad():
        out = body(*(params[k][:1] for k in ("pose", "shape", "global_orient", "transl")), layout=LANDMARK_LAYOUT)
    w = landmarks.weight * out.keypoint_valid.numpy()
    d = np.linalg.norm(out.keypoints[0].numpy() - landmarks.points, axis=1)
    return float((w * d).sum() / max(w.sum(), 1e-9) * 100)


def search(body, rows: dict, samples, viewpoint, landmarks, cfg, fitcfg, priors):
    """Every start fitted through ``cfg``'s stages (see the module doc).

    Returns:
        ``(problem (init: the fitted units, best first), energy (U,), logs, names)``.
    """
    logs: list[StageLog] = []
    lm = landmark_hypotheses(body, landmarks, cfg.retrieved) if landmarks is not None else None
    trusted = False
    if lm is not None:
        init, names = lm
        prob, _, logs, names = fit_hypotheses(body, scan_problem(rows, init), cfg.landmark_stages, fitcfg, priors,
                                              names)
        trusted = (landmarks.count >= cfg.trust_landmarks and
                   landmark_residual_cm(body, prob.init, landmarks) <= cfg.trust_cm)
    if not trusted:
        init, ynames = yaw_hypotheses(body, samples.fit_points, viewpoint, cfg.yaw_starts, seed=cfg.seed,
                                      poses=cfg.start_poses, keep=cfg.start_keep)
        yprob = scan_problem(rows, init)
        if lm is None:
            prob, names = yprob, ynames
        else:
            prob = interleave(prob, len(names), yprob, len(ynames), 1)
            names = names + ynames
    stages = cfg.stages
    if landmarks is not None and not trusted:
        stages = tuple(dataclasses.replace(s, weights=tuple((k, v * cfg.untrusted_landmarks if k == "scan_landmarks"
                                                             else v) for k, v in s.weights)) for s in stages)
    k = next((i for i, st in enumerate(stages) if st.name == cfg.perturb_after), None)
    if k is None or k == len(stages) - 1 or not cfg.perturb_deg:
        prob, energy, more, names = fit_hypotheses(body, prob, stages, fitcfg, priors, names)
        return prob, energy, logs + more, names
    prob, energy, more, names = fit_hypotheses(body, prob, stages[:k + 1], fitcfg, priors, names)
    logs += more
    t0 = time.perf_counter()
    for deg in cfg.perturb_deg:
        one, better = perturb_search(body, with_round(prob, stages[k]), stage_config(stages[k], landmarks is not None),
                                     fitcfg, priors, deg)
        if better:
            prob = prob.take(torch.zeros(1, dtype=torch.long), {n: v.clone() for n, v in one.init.items()})
            names = names[:1]
    logs.append(StageLog("perturb", time.perf_counter() - t0, 0, [], names[:1]))
    prob, energy, more, names = fit_hypotheses(body, prob, stages[k + 1:], fitcfg, priors, names)
    return prob, energy, logs + more, names
