"""The clothing layer of an image fit: offsets along the body's normals fitted to the person's mask.

SMPL+D for one photo (Alldieck et al. 2018, "Video Based Reconstruction of 3D People Models"):
the fitted body is held (its parameters, joints and keypoints stay the body result) and each
vertex ``v`` moves by ``d_v`` metres along its posed normal, so that the clothed silhouette
fills the person's mask where a bare body -- even at anny's heaviest build -- is thinner than
the clothes. The rest-pose offsets ``D_v = d_v R_v^-1 n_v`` (``R_v`` the vertex's blended
skinning matrix) are what ``body(..., rest_offsets=D)`` re-poses; linear blend skinning is
linear in them, so the clothed mesh is exactly ``P0 + d n``.

The energy, minimised over ``d`` by L-BFGS (:func:`~smplify.fitting.optimizer.lbfgs_batched`,
:data:`CLOTH_ITERS` iterations):

- the silhouette term's distance transforms both ways
  (:func:`smplify.fitting.terms.silhouette.silhouette_energy`) on all vertices, the mask
  samples (:data:`MASK_SAMPLES`) looking for their nearest among :data:`COVER_VERTICES`
  evenly spread ones;
- the SMPL+D coupling (offsets small, :func:`smplify.fitting.offset_terms.coupling_energy`),
  :data:`HOLD` times heavier on the hands and the face, which a mask does not resolve;
- the Laplacian of the rest-pose offsets (:func:`smplify.fitting.offset_terms.laplacian_energy`),
  so the layer stays a smooth surface.

``d`` is the graph-smoothed (:data:`SMOOTH_STEPS` neighbour averagings) image of the free
variable: a mask sample pulls the outline's few nearest vertices, the smoothing spreads the pull
over the patch of cloth around them. Weights and figures: docs/tuning.md, "Silhouette".
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp
import torch

from smplify.camera import project_points
from smplify.errors import LayoutError
from smplify.fitting.model_cache import per_model
from smplify.fitting.optimizer import energy_and_grad, lbfgs_batched
from smplify.fitting.offset_terms import coupling_energy, laplacian_energy, sparse_product, uniform_laplacian
from smplify.fitting.silhouette_rows import SilhouetteTarget, target_rows
from smplify.fitting.surface_points import farthest_points, vertex_normals
from smplify.fitting.terms.silhouette import image_normals, silhouette_energy
from smplify.keypoints import Keypoints2D
from smplify.util.threads import torch_threads

__all__ = ["ClothingLayer", "fit_clothing", "clothe_people", "with_clothing", "held_weights", "clothed_vertices", "CLOTH_ITERS", "SILHOUETTE",
           "COUPLING", "LAPLACIAN", "HOLD", "SMOOTH_STEPS", "THREADS", "MAX_STEP", "COVER_VERTICES", "MASK_SAMPLES", "HELD_PARTS"]

#: L-BFGS iterations of the layer's fit.
CLOTH_ITERS = 10
#: Weights of the silhouette part (percent of the person's size, robust, see the term), the
#: coupling and the Laplacian (both cm^2, means over the vertices).
SILHOUETTE = 1.0
COUPLING = 0.05
LAPLACIAN = 5.0
#: The optimiser's first (steepest-descent) step at most, metres of the free variable.
MAX_STEP = 0.02
#: Coupling multiplier on the held vertices (:func:`held_weights`).
HOLD = 100.0
#: Neighbour averagings between the free variable and the offsets.
SMOOTH_STEPS = 10
#: Vertices the mask samples look for their nearest among (farthest-point order), and mask samples.
COVER_VERTICES = 2048
MASK_SAMPLES = 1024
#: torch CPU threads of a layer's fit: the CLI fits layers in its writer thread, where torch's
#: default (every core) took 4-10 s per skier on a busy 2-core host against 1 s with one thread.
THREADS = 1
#: Body parts held near zero (with the front of the head, the face).
HELD_PARTS = ("left_hand", "right_hand")


@dataclasses.dataclass(frozen=True)
class ClothingLayer:
    """One person's clothing layer (``PersonFit.clothing``), the body's topology (``V`` its vertices).

    Attributes:
        offsets: ``(V, 3)`` float32 rest-pose offsets, metres, model frame: ``body(**person.params(),
            rest_offsets=offsets[None])`` re-poses the clothed body (:func:`clothed_vertices`).
        normal_offsets: ``(V,)`` float32 metres along the posed vertex normals (positive outward).
        vertices: ``(V, 3)`` float32 the clothed mesh, OpenCV camera frame, metres (as the body's
            vertices); ``None`` when read back without a body model (``load_result(vertices=False)``).
        seconds: wall seconds of the layer's fit (NaN when read back from a file).
    """

    offsets: np.ndarray
    normal_offsets: np.ndarray
    vertices: np.ndarray
    seconds: float


def held_weights(body) -> torch.Tensor:
    """``(V,)`` the coupling's per-vertex multiplier: :data:`HOLD` on :data:`HELD_PARTS` and on the
    head's vertices that face the front in the rest pose (the face), 1 elsewhere."""
    cache = per_model(body)
    if "clothing_held" not in cache:
        names = list(body.part_names)
        part = body.vertex_part
        held = torch.zeros(body.num_vertices, dtype=torch.bool)
        for n in HELD_PARTS:
            if n in names:
                held |= part == names.index(n)
        if "head" in names:
            with torch.no_grad():
                v = body(**body.zero_params(1), vertices=True).vertices[0]
            head = part == names.index("head")
            n = vertex_normals(v[None], body.faces)[0]
            c = v[head].mean(0)
            front = torch.nn.functional.normalize(_front(body, v) - c, dim=0)
            held |= head & ((n * front).sum(-1) > 0.3) & (((v - c) * front).sum(-1) > 0)
        cache["clothing_held"] = torch.where(held, HOLD, 1.0).to(torch.float32)
    return cache["clothing_held"]


def _front(body, v: torch.Tensor) -> torch.Tensor:
    """A point in front of the zero-pose head: the nose where the model regresses COCO keypoints,
    else the head's furthest vertex along +z."""
    try:
        with torch.no_grad():
            return body(**body.zero_params(1), layout="coco17").keypoints[0, 0]
    except LayoutError:  # a model without COCO keypoints: +z is the front of the models we ship
        return v[v[:, 2].argmax()]


def _graph(body) -> tuple[sp.csr_matrix, sp.csr_matrix, torch.Tensor]:
    """The body's uniform Laplacian ``(V, V)``, its neighbour-averaging matrix ``(I + A) / (deg + 1)``
    and the :data:`COVER_VERTICES` vertex ids first, then the others (all ``V``)."""
    cache = per_model(body)
    if "clothing_graph" not in cache:
        V = body.num_vertices
        f = body.faces.numpy()
        L = uniform_laplacian(f, V)
        A = (sp.eye(V, format="csr") - L).tocsr()
        A.data[:] = (A.data != 0).astype(np.float32)
        A = A + sp.eye(V, format="csr")
        A.data[:] = 1.0
        S = (sp.diags(1.0 / np.asarray(A.sum(1)).ravel()) @ A).tocsr().astype(np.float32)
        with torch.no_grad():
            rest = body(**body.zero_params(1), vertices=True).vertices[0].numpy()
        first = farthest_points(rest, min(COVER_VERTICES, V))
        rest_ids = np.setdiff1d(np.arange(V), first)
        cache["clothing_graph"] = (L, S, torch.as_tensor(np.concatenate([first, rest_ids])))
    return cache["clothing_graph"]


def _posed_frame(body, params: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """The held body's posed vertices ``(V, 3)`` and each vertex's skinning matrix ``(V, 3, 3)`` (the
    posed vertex's derivative in its rest-pose offset, exact for linear blend skinning)."""
    V = body.num_vertices
    unit = torch.zeros(4, V, 3)
    for k in range(3):
        unit[k + 1, :, k] = 1.0
    with torch.no_grad():
        v = body(**{k: x.expand(4, *x.shape[1:]) for k, x in params.items()}, vertices=True,
                 rest_offsets=unit).vertices.to(torch.float32)
    return v[0], (v[1:] - v[:1]).permute(1, 2, 0)                              # R[v][:, k] = d posed / d D_k


def clothed_vertices(body, params: dict[str, torch.Tensor], offsets: torch.Tensor) -> torch.Tensor:
    """``(V, 3)`` the body ``params`` (each ``(1, ...)``) re-posed with rest-pose ``offsets (V, 3)``."""
    with torch.no_grad():
        return body(**params, vertices=True, rest_offsets=offsets[None].to(torch.float32)).vertices[0]


def fit_clothing(body, params: dict, K, target: SilhouetteTarget, person: Keypoints2D,
                 iters: int | None = None, weights: dict[str, float] | None = None,
                 threads: int = THREADS) -> ClothingLayer:
    """Fit one person's clothing layer to ``target`` (their mask, see the module docstring).

    Args:
        body: the body model the person was fitted with.
        params: the fitted parameters (``pose``, ``shape``, ... as :meth:`PersonFit.params`), held.
        K: ``(3, 3)`` intrinsics of the image, pixels.
        target: the person's mask (:class:`~smplify.fitting.silhouette_rows.SilhouetteTarget`).
        person: their 2D keypoints (pixels; the mask's grid spans them too).
        iters: L-BFGS iterations (default :data:`CLOTH_ITERS`).
        weights: ``silhouette``, ``coupling``, ``laplacian`` overriding the module's defaults.
        threads: torch CPU threads of the fit (0: torch's own setting).
    """
    with torch_threads(threads):
        return _fit_clothing(body, params, K, target, person, CLOTH_ITERS if iters is None else int(iters), weights)


def _fit_clothing(body, params, K, target, person, iters, weights) -> ClothingLayer:
    t0 = time.perf_counter()
    w = {"silhouette": SILHOUETTE, "coupling": COUPLING, "laplacian": LAPLACIAN, **(weights or {})}
    p = {k: torch.as_tensor(np.asarray(v), dtype=torch.float32).reshape(1, *np.shape(v)) for k, v in params.items()}
    P0, R = _posed_frame(body, p)
    n = vertex_normals(P0[None], body.faces)[0]
    rest_dir = torch.linalg.solve(R, n.unsqueeze(-1)).squeeze(-1)              # D_v = d_v * rest_dir_v
    L, S, order = _graph(body)
    hold = held_weights(body)
    K = torch.as_tensor(np.asarray(K), dtype=torch.float32)[None]
    rows = {k: torch.as_tensor(v)[None] for k, v in target_rows(target, person, mask_samples=MASK_SAMPLES).items()}
    xy = person.xy[person.conf >= 0.05]
    rows["scale"] = torch.tensor([max(float(np.ptp(xy[:, 0])), float(np.ptp(xy[:, 1])), 20.0) if len(xy) >= 2
                                  else 100.0])
    Po, no = P0[order][None], n[order][None]

    def offsets_of(z):                                                        # (V, 1) -> (V,)
        d = z
        for _ in range(SMOOTH_STEPS):
            d = sparse_product(S, d)
        return d[:, 0]

    def energy(x, idx):
        d = offsets_of(x.T)
        pts = Po + d[order][None, :, None] * no
        e_sil = silhouette_energy(project_points(pts, K), image_normals(pts, no, K), rows, cover_points=COVER_VERTICES)
        D = (d[:, None] * rest_dir)[None]
        return (w["silhouette"] * e_sil + w["coupling"] * coupling_energy(D * hold.sqrt()[None, :, None])
                + w["laplacian"] * laplacian_energy(D, L))

    z = torch.zeros(1, body.num_vertices)
    if iters > 0:
        z = lbfgs_batched(energy_and_grad(energy), z, max_iters=iters, max_step=MAX_STEP)[0]
    z = z.T
    with torch.no_grad():
        d = offsets_of(z)
        D = d[:, None] * rest_dir
        verts = P0 + d[:, None] * n
    return ClothingLayer(offsets=D.numpy(), normal_offsets=d.numpy(), vertices=verts.numpy(),
                         seconds=time.perf_counter() - t0)


def clothe_people(body, result) -> list[ClothingLayer | None]:
    """Per person of ``result`` (a :class:`~smplify.fitting.result.FitResult`), their clothing layer
    fitted to the mask their keypoints carry (``--mask``), ``None`` for people not fitted or without
    a usable mask (:func:`~smplify.fitting.silhouette_rows.mask_problem`). Each layer sees its own
    mask only: with the other people's allowed too (where the person may be hidden, as the
    silhouette term's targets), the COCO median was 0.768 against 0.770 (docs/tuning.md, "Silhouette")."""
    from smplify.fitting.silhouette_rows import mask_problem

    cam = result.camera
    out: list[ClothingLayer | None] = []
    for p in result.people:
        if p.clothing is not None:  # fitted already (``with_clothing``): the same layer
            out.append(p.clothing)
            continue
        kp = p.keypoints2d
        mask = getattr(kp, "mask", None)
        if not p.ok or mask is None or mask_problem(mask, (cam.height, cam.width)):
            out.append(None)
            continue
        out.append(fit_clothing(body, p.params(), cam.K_tensor().numpy(), SilhouetteTarget(mask), kp))
    return out


def with_clothing(body, result):
    """``result`` with each person's ``clothing`` set (:func:`clothe_people`; ``None`` where they have
    no usable mask). The body result is untouched: the layer holds the fitted parameters."""
    layers = clothe_people(body, result)
    people = tuple(dataclasses.replace(p, clothing=c) for p, c in zip(result.people, layers))
    return dataclasses.replace(result, people=people)
