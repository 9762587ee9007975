"""Pose retrieval for starting points: the corpus poses whose projection looks like the 2D input.

Gradient-based fitting lands in the basin of its starting pose, and a mean pose starts many
limbs in the wrong depth basin. So the fitter also starts from poses looked up in the training
corpus: every corpus pose (rest shape) is turned by each of ``Y`` yaws, projected
orthographically, aligned to the observed keypoints by the best 2D similarity (scale, in-plane
rotation, translation; closed form) and scored by the confidence-weighted residual relative to
the person's size. The best ``n`` (pose, yaw) pairs with distinct yaws become hypotheses.

The corpus also gives the other starting poses: its mean (:func:`mean_pose`) and k-means
centres of it (:func:`pose_inits`). Without a corpus for the body, rest poses stand in.
"""

from __future__ import annotations

import math
import re

import numpy as np

import torch

from smplify.fitting.init import yaw_rotvec
from smplify.fitting.model_cache import per_model

__all__ = ["corpus_bank", "retrieve_starts", "mean_pose", "pose_inits"]


def mean_pose(body) -> torch.Tensor:
    """``(J-1, 3)`` a plausible starting pose: the mean of the training corpus when it exists for
    this body (rotation vectors averaged per joint), else the rest pose."""
    cache = per_model(body)
    if "mean_pose" not in cache:
        pose = torch.zeros(body.num_pose_joints, 3)
        try:
            from smplify.priors.corpus import load_corpus

            c = load_corpus("train", body.name)
            if c.shape[1:] == pose.shape:
                pose = torch.as_tensor(c, dtype=torch.float32).mean(0)
        except Exception:  # noqa: BLE001 - no corpus: start from the rest pose
            pass
        cache["mean_pose"] = pose
    return cache["mean_pose"]


def pose_inits(body, n: int, seed: int = 0) -> torch.Tensor:
    """``(n, J-1, 3)`` diverse plausible starting poses: the corpus mean first, then the centres of
    a k-means (``n - 1`` clusters, joint rotation vectors) of the training corpus. Rest poses fill
    in when there is no corpus for this body."""
    cache = per_model(body)
    key = ("pose_inits", n, seed)
    if key in cache:
        return cache[key]
    out = [mean_pose(body)]
    if n > 1:
        try:
            from smplify.priors.corpus import load_corpus

            c = torch.as_tensor(load_corpus("train", body.name), dtype=torch.float32).flatten(1)
            g = torch.Generator().manual_seed(seed)
            cent = c[torch.randperm(len(c), generator=g)[: n - 1]].clone()
            for _ in range(15):
                lab = torch.cdist(c, cent).argmin(1)
                for k in range(n - 1):
                    m = lab == k
                    if bool(m.any()):
                        cent[k] = c[m].mean(0)
            # most populated clusters first
            counts = torch.bincount(torch.cdist(c, cent).argmin(1), minlength=n - 1)
            cent = cent[torch.argsort(counts, descending=True)]
            out += list(cent.view(n - 1, -1, 3))
        except Exception:  # noqa: BLE001 - no corpus
            out += [torch.zeros(body.num_pose_joints, 3)] * (n - 1)
    cache[key] = torch.stack(out)
    return cache[key]


def corpus_bank(body, layout: str, max_poses: int = 6000, seed: int = 0):
    """``(poses (N, J-1, 3), keypoints (N, K, 3))``: training-corpus poses and their rest-shape
    keypoints of ``layout`` in the model frame, each pose's centred on their mean (the 2D
    alignment ignores translation; centred, its variances lose no float32 precision); cached,
    or ``None`` without a corpus."""
    cache = per_model(body)
    key = ("corpus_bank", layout, max_poses, seed)
    if key in cache:
        return cache[key]
    try:
        from smplify.priors.corpus import load_corpus

        poses = torch.as_tensor(load_corpus("train", body.name), dtype=torch.float32)
    except Exception:  # noqa: BLE001 - no corpus for this body
        cache[key] = None
        return None
    if len(poses) > max_poses:
        g = torch.Generator().manual_seed(seed)
        poses = poses[torch.randperm(len(poses), generator=g)[:max_poses]]
    kp = _bank_keypoints(body, poses, layout)
    cache[key] = (poses, kp - kp.mean(1, keepdim=True))
    return cache[key]


def _bank_keypoints(body, poses: torch.Tensor, layout: str) -> torch.Tensor:
    """``(N, K, 3)`` rest-shape keypoints of ``poses`` (N, J-1, 3), metres, model frame.

    Posing the 6000 corpus poses costs about 0.35 s of CPU, the same in every process, so the
    result is kept on disk (:func:`~smplify.fitting.table_cache.cached_table`). Its key holds the
    poses and the keypoints of four of them posed now: another model, joint set or layout poses
    them differently and gets its own file, so a stale file is never read."""
    from smplify.fitting.table_cache import cached_table

    def pose(chunk: torch.Tensor) -> torch.Tensor:
        p = body.zero_params(len(chunk))
        return body(chunk, p["shape"], p["global_orient"], p["transl"], layout=layout).keypoints

    def compute() -> np.ndarray:
        with torch.no_grad():
            return torch.cat([pose(c) for c in poses.split(1024)]).numpy()

    with torch.no_grad():
        probe = pose(poses[:4]).numpy()
    name = "corpus_bank-" + re.sub(r"[^A-Za-z0-9_-]", "_", f"{body.name}-{layout}")
    return torch.from_numpy(cached_table(name, (poses.numpy(), probe), (), compute))


def retrieve_starts(bank, xy: torch.Tensor, conf: torch.Tensor, n: int, num_yaws: int = 12,
                    min_yaw_gap_deg: float = 45.0) -> list[tuple[torch.Tensor, float, float]]:
    """The ``n`` best ``(pose (J-1, 3), yaw_rad, roll_rad)`` starts for one person (``roll``: the
    in-plane rotation of the best 2D alignment, see :func:`smplify.fitting.init.oriented_rotvec`).

    Args:
        bank: from :func:`corpus_bank`.
        xy: ``(K, 2)`` observed keypoints, pixels; conf: ``(K,)`` weights (0 = missing).
        n: starts to return (fewer when the yaws run out).
        num_yaws: yaws tried, evenly spaced.
        min_yaw_gap_deg: returned starts differ in yaw by at least this much.
    """
    poses, kp = bank
    w = conf.float()
    if float(w.sum()) <= 0:
        return []
    w = w / w.sum()
    t = xy.float() - (w[:, None] * xy).sum(0)
    tt = (w * (t * t).sum(-1)).sum()
    # Every yaw at once, from moments of the bank under this query's weights: with the
    # alignment's 2D complex form (p = P_x + i P_y centred, tc the centred target),
    # cross = sum w conj(p) tc and pp = sum w |p|^2 are linear / quadratic in the rotated points,
    # so they come from (N, 3) first and (N, 3, 3) second moments instead of rotating all N x K
    # points per yaw.
    yaws = [2 * math.pi * k / num_yaws for k in range(num_yaws)]
    R = _rotmat(yaw_rotvec(torch.tensor(yaws)))                           # (Y, 3, 3)
    a, b = w * t[:, 0], w * t[:, 1]                                       # sum a = sum b = 0
    Ma, Mb, Mw = (torch.einsum("nkd,k->nd", kp, v) for v in (a, b, w))     # (N, 3)
    S = torch.einsum("nkd,nke,k->nde", kp, kp, w)                         # (N, 3, 3)
    r0, r1 = R[:, 0], R[:, 1]                                             # (Y, 3): camera x, y rows
    re = Ma @ r0.T + Mb @ r1.T                                            # (N, Y)
    im = Mb @ r0.T - Ma @ r1.T
    var = lambda r: torch.einsum("yd,nde,ye->ny", r, S, r) - (Mw @ r.T) ** 2  # noqa: E731
    pp = (var(r0) + var(r1)).clamp_min(1e-12)
    res = ((tt - (re * re + im * im) / pp) / tt.clamp_min(1e-12)).T       # (Y, N) relative residual
    # keep only upright-ish alignments (in-plane rotation within +-60 degrees)
    ang = torch.atan2(im, re).T
    res = torch.where(ang.abs() < math.radians(60), res, torch.full_like(res, float("inf")))
    best = torch.argmin(res, dim=1)                                       # (Y,)
    cands = [(float(res[k, i]), yaws[k], int(i), float(ang[k, i])) for k, i in enumerate(best.tolist())]
    cands.sort()
    out: list[tuple[torch.Tensor, float, float]] = []
    for r, yaw, i, roll in cands:
        if not math.isfinite(r):
            continue
        if all(_yaw_gap(yaw, y) >= math.radians(min_yaw_gap_deg) for _, y, _ in out):
            out.append((poses[i], yaw, roll))
        if len(out) >= n:
            break
    return out


def _yaw_gap(a: float, b: float) -> float:
    d = abs(a - b) % (2 * math.pi)
    return min(d, 2 * math.pi - d)


def _rotmat(rv: torch.Tensor) -> torch.Tensor:
    import roma

    return roma.rotvec_to_rotmat(rv)
