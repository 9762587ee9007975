"""The data rows of scan registration problems, and what the scan terms derive from them once per
correspondence round.

A registration (:mod:`smplify.register`) is a :class:`~smplify.fitting.problem.FitProblem` whose
rows hold the scan (registration frame: metres, +y up), one row per problem:

- ``scan_points (B, N, 3)``, ``scan_point_weight (B, N)`` (0 = padding): the samples the
  scan-to-model term explains;
- ``scan_dense (B, Nd, 3)``, ``scan_dense_normals (B, Nd, 3)``: the denser samples the
  model-to-scan term pulls model points to, with their unit normals;
- ``scan_frame (B,)`` long: rows with the same value hold the same scan (hypotheses of one scan,
  or one frame of a sequence), so a round builds one KD-tree per scan;
- ``scan_viewpoint (B, 3)``: a single-view sensor's position, NaN for scans seen from all round;
- ``scan_model_index (B, M)`` long: the model vertices of the model-to-scan term;
- ``scan_sigma_cm (B,)``: the Geman-McClure scale of both terms this round, cm;
- ``scan_point_count (B,)``, ``scan_model_count (B,)`` long: the round uses the first that many
  scan points and model points (a coarse round needs fewer; the samples are in random order);
- ``scan_live (B,)`` bool: this round's correspondences are found on the bodies being
  evaluated, again once a body has moved (large motions: the start of a registration;
  :mod:`~smplify.fitting.live_pairs`), rather than once;
- ``scan_outside_weight (B,)``: the weight of scan points outside the body (clothing, hair: the
  body lies under them) relative to those inside it; ``scan_inside_weight (B,)``: likewise of
  model points inside the scan (under clothing) relative to those outside it;
- ``scan_landmarks (B, K, 3)``, ``scan_landmark_weight (B, K)``: 3D landmarks in the problem's
  keypoint layout (:class:`~smplify.fitting.terms.scan_landmarks.ScanLandmarks`).

Correspondences are found once per round from the bodies at the problem's ``init`` (the caller
runs each round as its own fit; a ``scan_live`` round refreshes them as the bodies move, :mod:`~smplify.fitting.live_pairs`): candidate triangles for every scan point, the nearest scan
sample and its normal for every model point, which model points a single-view sensor sees. The
distances themselves are exact functions of the parameters within a round (the closest of the
candidate triangles; the plane of the nearest sample), so the optimiser sees a smooth energy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from smplify.fitting.model_cache import per_model

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

__all__ = ["init_vertices", "scan_trees", "body_ring_triangles", "used_points", "used_model"]


def init_vertices(body, prob) -> torch.Tensor:
    """``(B, V, 3)`` the meshes of ``prob.init`` (no gradient; the last one is kept, since both scan
    terms prepare from the same bodies)."""
    cache = per_model(body)
    init = prob.init
    tensors = tuple(init[k] for k in ("pose", "shape", "global_orient", "transl"))
    key = tuple(t._version for t in tensors)
    hit = cache.get("scan_init_vertices")
    # the same tensor objects (held by the cache, so never freed and reused) at the same version
    if hit is not None and len(hit[0]) == 4 and all(a is b for a, b in zip(hit[0], tensors)) and hit[1] == key:
        return hit[2]
    with torch.no_grad():
        v = body(*tensors, vertices=True).vertices
    cache["scan_init_vertices"] = (tensors, key, v)
    return v


def scan_trees(data) -> dict[int, tuple[cKDTree, int]]:
    """``scan_frame value -> (cKDTree of its dense samples, a row holding them)`` of the rows ``data``."""
    frames = data["scan_frame"].tolist()
    out = {}
    for b, f in enumerate(frames):
        if f not in out:
            from scipy.spatial import cKDTree  # scipy.spatial's import (0.4 s): only where scans are fitted

            out[f] = (cKDTree(data["scan_dense"][b].numpy()), b)
    return out


def body_ring_triangles(body, width: int = 16) -> np.ndarray:
    """:func:`~smplify.fitting.proximity.ring_triangles` of the body's rest mesh (cached per model)."""
    cache = per_model(body)
    key = ("ring_triangles", width)
    if key not in cache:
        from smplify.fitting.proximity import ring_triangles
        from smplify.fitting.table_cache import cached_table

        with torch.no_grad():
            v = body(**body.zero_params(1), vertices=True).vertices[0].double().numpy()
        f = body.faces.numpy()
        cache[key] = cached_table("ring_triangles", (v, f), (width,), lambda: ring_triangles(v, f, width))
    return cache[key]


def used_points(data) -> tuple[torch.Tensor, torch.Tensor]:
    """``(points (B, n, 3), weight (B, n))``: the scan points this round uses."""
    n = int(data["scan_point_count"][0]) if "scan_point_count" in data else data["scan_points"].shape[1]
    return data["scan_points"][:, :n], data["scan_point_weight"][:, :n]


def used_model(data) -> torch.Tensor:
    """``(B, m)`` the model points this round uses."""
    idx = data["scan_model_index"]
    return idx[:, :int(data["scan_model_count"][0])] if "scan_model_count" in data else idx
