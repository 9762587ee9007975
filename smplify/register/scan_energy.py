"""One stage's energy of a registration: the scan terms, the landmarks and the priors, weighted by
name (:class:`~smplify.register.config.ScanStage`), as ``fn(x, idx) -> (A,)`` for the batched
L-BFGS.

:class:`ScanTarget` holds what each frame's scan offers the terms (fit samples, the dense
samples' KD-tree and normals, a viewpoint, landmarks); :class:`Round` the correspondences fixed
for one round: the model points the scan can see (a single-view sensor's visibility changes
slowly). Every evaluation finds each scan sample's candidate triangles on the current meshes
(the triangles around its nearest vertices, cKDTree) and each model point's nearest dense scan
sample, without gradient: both terms are then functions of the parameters alone, and one
L-BFGS run per stage keeps its curvature history instead of restarting at every new set of
correspondences.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
import torch
from scipy.spatial import cKDTree

from smplify.register.proximity import candidate_triangles, point_to_surface_d2, vertex_faces
from smplify.register.scan_terms import landmark_energy, model_to_scan_energy, scan_to_model_energy
from smplify.render.scene import vertex_normals
from smplify.register.visibility import visible_from

__all__ = ["ScanTarget", "Round", "make_round", "stage_energy", "LANDMARK_LAYOUT"]

#: the layout of 3D landmarks (the bundled detector's, so automatic landmarks need no mapping)
LANDMARK_LAYOUT = "blazepose33"


@dataclasses.dataclass
class ScanTarget:
    """The scans of ``T`` frames, as the terms use them (registration frame, metres).

    Attributes:
        points: ``(T, N, 3)`` fit samples (padded). point_weight: ``(T, N)`` (0 = padding).
        dense: per frame ``(Nd, 3)`` samples; trees: their cKDTrees; normals: their normals.
        viewpoints: per frame a sensor position or ``None``.
        landmarks: ``(T, K, 3)`` in :data:`LANDMARK_LAYOUT`, or ``None``; landmark_weight ``(T, K)``.
    """

    points: torch.Tensor
    point_weight: torch.Tensor
    dense: list
    trees: list
    normals: list
    viewpoints: list
    landmarks: torch.Tensor | None = None
    landmark_weight: torch.Tensor | None = None

    def __post_init__(self) -> None:
        # the dense samples and normals as (T, Nd, 3) tensors (padded by repeating the first)
        Nd = max(len(d) for d in self.dense)
        pad = lambda a: np.concatenate([a, np.repeat(a[:1], Nd - len(a), 0)])  # noqa: E731
        self.dense_t = torch.as_tensor(np.stack([pad(d) for d in self.dense]), dtype=torch.float32)
        self.normals_t = torch.as_tensor(np.stack([pad(n) for n in self.normals]), dtype=torch.float32)
        self.points_np = self.points.numpy().astype(np.float64)

    @classmethod
    def from_samples(cls, samples: Sequence, viewpoints: Sequence, landmarks=None) -> "ScanTarget":
        N = max(len(s.fit_points) for s in samples)
        pts = torch.zeros(len(samples), N, 3)
        w = torch.zeros(len(samples), N)
        for t, s in enumerate(samples):
            pts[t, :len(s.fit_points)] = torch.as_tensor(s.fit_points, dtype=torch.float32)
            w[t, :len(s.fit_points)] = 1.0
        lm = lw = None
        if landmarks is not None and any(x is not None for x in landmarks):
            K = next(x for x in landmarks if x is not None).points.shape[0]
            lm, lw = torch.zeros(len(samples), K, 3), torch.zeros(len(samples), K)
            for t, x in enumerate(landmarks):
                if x is not None:
                    lm[t] = torch.as_tensor(x.points, dtype=torch.float32)
                    lw[t] = torch.as_tensor(x.weight, dtype=torch.float32)
        return cls(pts, w, [s.dense_points for s in samples], [cKDTree(s.dense_points) for s in samples],
                   [s.dense_normals for s in samples], list(viewpoints), lm, lw)

    @property
    def frames(self) -> int:
        return int(self.points.shape[0])


@dataclasses.dataclass
class Round:
    """Correspondences of one round for ``B`` bodies (units x frames, unit-major).

    Attributes:
        model_weight: ``(B, M)`` 1 where the model point may be pulled to the scan.
    """

    model_weight: torch.Tensor


_VF: dict = {}


def _vertex_faces(faces: np.ndarray, num_vertices: int) -> np.ndarray:
    key = (faces.shape, num_vertices, faces[:4].tobytes())
    if key not in _VF:
        _VF[key] = vertex_faces(faces, num_vertices)
    return _VF[key]


def make_round(vertices: torch.Tensor, faces: np.ndarray, target: ScanTarget, model_idx: torch.Tensor) -> Round:
    """Visibility of the model points ``model_idx`` on posed meshes ``vertices`` ``(B, V, 3)``
    (frame ``b % T``) from their frame's sensor; all visible for scans seen from all around."""
    V = vertices.detach().numpy().astype(np.float64)
    T = target.frames
    mw = np.ones((len(V), len(model_idx)), np.float32)
    mi = model_idx.numpy()
    for b, v in enumerate(V):
        t = b % T
        if target.viewpoints[t] is not None:
            n = vertex_normals(v.astype(np.float32), faces)
            mw[b] = visible_from(v, n, np.asarray(target.viewpoints[t]))[mi]
    return Round(torch.from_numpy(mw))


def _nearest(model_points: torch.Tensor, target: ScanTarget, frames: torch.Tensor):
    """Each model point's nearest dense scan sample and its normal: ``(A, M, 3)`` each, no gradient."""
    mp = model_points.detach().numpy()
    j = np.stack([target.trees[int(t)].query(mp[a])[1] for a, t in enumerate(frames.tolist())])
    rows = torch.arange(len(mp))[:, None]
    jt = torch.from_numpy(j)
    return target.dense_t[frames][rows, jt], target.normals_t[frames][rows, jt]


def _candidates(vertices: torch.Tensor, target: ScanTarget, frames: torch.Tensor, vf: np.ndarray, k: int):
    """``(A, N, k * m)`` candidate triangles of each frame's fit samples on meshes ``(A, V, 3)``."""
    V = vertices.detach().numpy()
    pts = target.points_np
    return torch.from_numpy(np.stack([candidate_triangles(pts[int(t)], V[a], None, k, vf)
                                      for a, t in enumerate(frames.tolist())]))


def stage_energy(body, params, free, stage, target: ScanTarget, rnd: Round, priors, faces_t: torch.Tensor,
                 model_idx: torch.Tensor, extra_terms: Sequence[Callable] = (), k: int = 2) -> Callable:
    """``energy(x (A, n), idx (A,)) -> (A,)`` of ``stage`` for units ``idx`` of ``params``
    (:class:`~smplify.register.params.ScanParams`). Extra terms are ``term(p, out, stage) -> (A*T,)``."""
    w = stage.weight
    sigma = stage.sigma_cm
    use_lm = target.landmarks is not None and w("landmarks") > 0
    T = params.T
    vf = _vertex_faces(faces_t.numpy(), body.num_vertices)
    pose_prior, bending, shape_prior = (getattr(priors.terms.get(n), "prior", None)
                                        for n in ("pose_prior", "bending", "shape_prior"))

    def energy(x, idx):
        p = params.model(x, free, idx)
        members = (idx[:, None] * T + torch.arange(T)).reshape(-1)
        out = body(p["pose"], p["shape"], p["global_orient"], p["transl"], vertices=True,
                   layout=LANDMARK_LAYOUT if use_lm else None, rest_offsets=p["offsets"])
        verts = out.vertices
        fr = members % T
        cand = _candidates(verts, target, fr, vf, k)
        d2, _ = point_to_surface_d2(target.points[fr], verts, faces_t, cand)
        e = w("scan_to_model") * scan_to_model_energy(d2, sigma, target.point_weight[fr])
        if w("model_to_scan") > 0:
            mp = verts[:, model_idx]
            tg, nm = _nearest(mp, target, fr)
            e = e + w("model_to_scan") * model_to_scan_energy(mp, tg, sigma, rnd.model_weight[members], nm)
        if use_lm:
            e = e + w("landmarks") * landmark_energy(out.keypoints, target.landmarks[fr],
                                                     target.landmark_weight[fr] * out.keypoint_valid, 5.0)
        if w("pose_prior") > 0 and pose_prior is not None:
            e = e + w("pose_prior") * pose_prior(p["pose"])
        if w("bending") > 0 and bending is not None:
            e = e + w("bending") * bending(p["pose"])
        if w("shape_prior") > 0 and shape_prior is not None and "shape" in free:
            e = e + w("shape_prior") * shape_prior(p["shape"]) / T
        for term in extra_terms:
            e = e + term(p, out, stage)
        return e.view(len(idx), T).sum(1)

    return energy
