"""Closest points on triangle meshes, batched in torch, with KD-tree candidate search.

The scan-to-model distance of a scan point is its distance to the closest point of the model's
*surface* (a triangle), not to the nearest vertex: anny's triangles are about 1 cm across, so a
nearest-vertex distance would floor every residual at a few millimetres. Candidates come from a
``scipy.spatial.cKDTree`` over the posed mesh's vertices (the triangles around each point's
nearest vertices, detached, found once per correspondence round); the exact closest point on
each candidate (Ericson, "Real-Time Collision Detection", 2005, section 5.1.5) is computed in
torch, so its distance is differentiable in the mesh vertices. Lengths are metres.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

__all__ = ["closest_point_on_triangles", "triangle_barycentrics", "vertex_faces", "candidate_triangles",
           "ring_triangles", "ring_candidates", "point_to_surface_d2", "SurfaceHit"]


def _dot(a, b) -> torch.Tensor:
    """``a . b`` of two vectors given as their ``(x, y, z)`` component tensors (summed in that
    order: the same floats as ``(a * b).sum(-1)`` at about a quarter of its cost, a reduction over
    a last dimension of 3 being slow)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sub(a, b) -> tuple:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _select(mask: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """``torch.where(mask, x, y)`` for finite ``x``, ``y``, as a ``lerp`` by the mask's 0 / 1
    (exact then: ``y + 0 (x - y)`` and ``x - (x - y) 0``), about 20x faster on the CPU."""
    return torch.lerp(y, x, mask.to(x.dtype))


def _barycentrics(p, a, b, c) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`triangle_barycentrics` on ``(x, y, z)`` component tensors (broadcasting): ``(v, w)``."""
    ab, ac, ap = _sub(b, a), _sub(c, a), _sub(p, a)
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = _sub(p, b)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = _sub(p, c)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    eps = 1e-20

    def safe(den):
        return _select(den.abs() < eps, torch.full_like(den, eps), den)

    # interior first, overwritten by the Voronoi regions that apply: edges, then corners, which win
    denom = safe(va + vb + vc)
    v, w = vb / denom, vc / denom
    zero, one = torch.zeros_like(v), torch.ones_like(v)

    def put(mask, vv, ww):  # torch.where(mask, vv, v) as _select, the mask converted once
        nonlocal v, w
        m = mask.to(v.dtype)
        v, w = torch.lerp(v, vv, m), torch.lerp(w, ww, m)

    e43, e56 = d4 - d3, d5 - d6
    t_bc = (e43 / safe(e43 + e56)).clamp(0, 1)
    put((va <= 0) & (e43 >= 0) & (e56 >= 0), 1 - t_bc, t_bc)
    t_ac = (d2 / safe(d2 - d6)).clamp(0, 1)
    put((vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, t_ac)
    t_ab = (d1 / safe(d1 - d3)).clamp(0, 1)
    put((vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, zero)
    put((d6 >= 0) & (d5 <= d6), zero, one)
    put((d3 >= 0) & (d4 <= d3), one, zero)
    put((d1 <= 0) & (d2 <= 0), zero, zero)
    return v, w


def triangle_barycentrics(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Barycentric weights ``(..., 2)`` ``(v, w)`` of the point of triangle ``abc`` closest to ``p``
    (the point is ``a + v (b - a) + w (c - a)``), elementwise over any batch shape ``(..., 3)``.

    Degenerate (zero-area) triangles give a point of one of their edges or corners, never NaN.
    """
    # broadcast_tensors, not broadcast_shapes: the latter imports sympy on first use (about 1 s)
    v, w = _barycentrics(*(x.unbind(-1) for x in torch.broadcast_tensors(p, a, b, c)))
    return torch.stack([v, w], -1)


def closest_point_on_triangles(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor,
                               c: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` the point of triangle ``abc`` closest to ``p`` (:func:`triangle_barycentrics`)."""
    vw = triangle_barycentrics(p, a, b, c)
    return a + (b - a) * vw[..., :1] + (c - a) * vw[..., 1:]


def vertex_faces(faces: np.ndarray, num_vertices: int) -> np.ndarray:
    """``(V, m)`` the triangles around each vertex, padded by repeating the first (``m`` = the
    largest valence); a vertex in no triangle gets triangle 0."""
    f = np.asarray(faces, np.int64)
    vid = f.ravel()
    fid = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(vid, kind="stable")
    vid, fid = vid[order], fid[order]
    counts = np.bincount(vid, minlength=num_vertices)
    m = max(int(counts.max()), 1)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(vid)) - start[vid]
    out = np.zeros((num_vertices, m), np.int64)
    out[vid, slot] = fid
    first = np.where(counts > 0, out[:, 0], 0)
    pad = np.arange(m)[None] >= counts[:, None]
    out[pad] = np.broadcast_to(first[:, None], out.shape)[pad]
    return out


def candidate_triangles(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, k: int = 2,
                        vf: np.ndarray | None = None, width: int | None = None) -> np.ndarray:
    """Candidate triangles of each point: those around its ``k`` nearest vertices (the closest
    triangle of a body mesh with near-uniform triangles is almost always among them).

    Args:
        points: ``(N, 3)``; vertices: ``(V, 3)`` one posed mesh; faces ``(F, 3)``;
        vf: :func:`vertex_faces` of ``faces`` (computed when not given).
        width: keep each point's distinct candidates, padded (by repeating its first) or cut
            to ``width`` columns; ``None`` keeps all ``k * m`` (repeats included).
    Returns:
        ``(N, width or k * m)`` int64 triangle indices.
    """
    vf = vertex_faces(faces, len(vertices)) if vf is None else vf  # faces may be None with vf
    from scipy.spatial import cKDTree  # imported on use: photo fits never need it (0.4 s a process)

    _, nn = cKDTree(vertices).query(points, k=k)
    cand = vf[nn.reshape(len(points), k)].reshape(len(points), -1)
    if width is None:
        return cand
    # distinct per row: sort, push repeats to the end, keep the first ``width``
    c = np.sort(cand, 1)
    big = np.iinfo(np.int64).max
    c[:, 1:][c[:, 1:] == c[:, :-1]] = big
    c = np.sort(c, 1)[:, :width]
    if c.shape[1] < width:
        c = np.concatenate([c, np.full((len(c), width - c.shape[1]), big)], 1)
    return np.where(c == big, c[:, :1], c)


def ring_triangles(vertices: np.ndarray, faces: np.ndarray, width: int = 16) -> np.ndarray:
    """``(V, width)`` each vertex's candidate triangles: those around it and around its
    neighbours (its two-ring), the ``width`` whose centroids are nearest to it on the mesh
    ``vertices`` ``(V, 3)`` (a rest mesh: the table holds for every pose), padded by repeating
    the nearest; equal distances go to the lower triangle index. With it a point's candidates
    need one nearest-vertex query (:func:`ring_candidates`) and no per-point sorting.

    The two-ring is the pattern of a sparse product (vertex-triangle incidences): each
    triangle once per row, no dense ``(V, m^2)`` table to sort. A vertex in no triangle takes
    triangle 0 as its own (as :func:`vertex_faces` does)."""
    from scipy import sparse

    f = np.asarray(faces, np.int64)
    x = np.asarray(vertices, np.float64)
    V, F = len(x), len(f)
    inc = sparse.csr_matrix((np.ones(3 * F), (f.ravel(), np.repeat(np.arange(F), 3))), shape=(V, F))
    lonely = np.flatnonzero(np.diff(inc.indptr) == 0)
    around = inc + sparse.csr_matrix((np.ones(len(lonely)), (lonely, np.zeros(len(lonely), np.int64))),
                                     shape=(V, F))
    ring = ((around @ inc.T) @ inc).tocsr()
    ring.sort_indices()
    rows = np.repeat(np.arange(V), np.diff(ring.indptr))
    tri = ring.indices.astype(np.int64)
    d = np.linalg.norm(x[f].mean(1)[tri] - x[rows], axis=-1)
    order = np.lexsort((tri, d, rows))                      # per row: nearest first, then index
    pos = np.arange(len(order)) - ring.indptr[rows]
    keep = pos < width
    out = np.full((V, width), -1, np.int64)
    out[rows[keep], pos[keep]] = tri[order][keep]
    return np.where(out >= 0, out, out[:, :1])


def ring_candidates(points: np.ndarray, vertices: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``(N, width)`` candidate triangles of ``points`` ``(N, 3)`` on the posed mesh ``vertices``:
    the :func:`ring_triangles` ``table`` row of each point's nearest vertex."""
    from scipy.spatial import cKDTree

    # an unbalanced tree of 32-point leaves builds faster and finds the same nearest vertices
    # (3.3 against 4.5 ms for anny's 13,718 vertices and 3000 points)
    _, nn = cKDTree(vertices, leafsize=32, balanced_tree=False, compact_nodes=False).query(points, k=1)
    return table[nn]


class SurfaceHit(NamedTuple):
    """:func:`point_to_surface_d2`'s answer: ``d2 (B, N)`` m^2 (differentiable), ``closest (B, N,
    3)`` (differentiable), ``outside (B, N)`` bool: the point lies on the outer side of its
    closest triangle (counter-clockwise triangles facing out, as a body model's are)."""

    d2: torch.Tensor
    closest: torch.Tensor
    outside: torch.Tensor


def _closest_candidate(points: torch.Tensor, vertices: torch.Tensor, faces: torch.Tensor,
                       cand: torch.Tensor, chunk: int = 1 << 17) -> torch.Tensor:
    """``(B, N, 1)`` the column of ``cand`` ``(B, N, k)`` holding each point's closest triangle
    (the first of equals). Coordinates component by component (``(3, B, n, k)`` gathered with one
    ``index_select``), so every elementwise operation runs on contiguous memory, in blocks of
    about ``chunk`` point-triangle pairs that stay in the CPU's cache (the operations are
    memory-bound: x1.6 over one block of 8 x 3000 x 16 pairs)."""
    B, N, k = cand.shape
    V = vertices.shape[1]
    comp = vertices.permute(2, 0, 1).reshape(3, B * V)
    corners = faces.T.contiguous()
    offset = (torch.arange(B, device=cand.device) * V)[:, None]
    step = max(1, chunk // max(B * k, 1))
    out = []
    for s in range(0, N, step):
        c = cand[:, s:s + step]
        n = c.shape[1]
        corner = corners.index_select(1, c.reshape(-1)).view(3, B, n * k) + offset   # into comp
        g = comp.index_select(1, corner.reshape(-1)).view(3, 3, B, n, k)   # (xyz, corner, B, n, k)
        a, b, c3 = g.unbind(1)
        p = points[:, s:s + step].permute(2, 0, 1)[..., None].expand(3, B, n, k).contiguous()
        v, w = _barycentrics(p, a, b, c3)
        d2 = sum((a[i] + (b[i] - a[i]) * v + (c3[i] - a[i]) * w - p[i]) ** 2 for i in range(3))
        out.append(d2.argmin(-1, keepdim=True))
    return torch.cat(out, 1) if out else torch.zeros(B, 0, 1, dtype=torch.long)


def point_to_surface_d2(points: torch.Tensor, vertices: torch.Tensor, faces: torch.Tensor,
                        cand: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Squared distance of each point to the closest of its candidate triangles.

    The closest triangle and the closest point's barycentric weights are found without gradient;
    the point is then rebuilt from the triangle's corners with those weights fixed. By the
    envelope theorem that gives the exact gradient of the distance in the vertices (and in the
    points) at a fraction of the cost of differentiating the search.

    Args:
        points: ``(B, N, 3)`` or ``(N, 3)`` (shared by the batch), metres.
        vertices: ``(B, V, 3)`` posed meshes, metres (differentiable).
        faces: ``(F, 3)`` long.
        cand: ``(B, N, k)`` long candidate triangles (:func:`candidate_triangles`).
    Returns:
        :class:`SurfaceHit` ``(d2, closest, outside)``.
    """
    B, N, k = cand.shape
    if points.dim() == 2:
        points = points.expand(B, N, 3)
    bidx = torch.arange(B, device=vertices.device)[:, None, None]
    with torch.no_grad():
        best = _closest_candidate(points.detach(), vertices.detach(), faces, cand)  # (B, N, 1)
        tri = cand.gather(-1, best).squeeze(-1)                                 # (B, N)
        c0 = vertices.detach()[bidx, faces[tri]]                                # (B, N, 3, 3)
        vw = triangle_barycentrics(points.detach(), c0[..., 0, :], c0[..., 1, :], c0[..., 2, :])
        normal = torch.linalg.cross(c0[..., 1, :] - c0[..., 0, :], c0[..., 2, :] - c0[..., 0, :])
        q0 = c0[..., 0, :] + (c0[..., 1, :] - c0[..., 0, :]) * vw[..., :1] + (c0[..., 2, :] - c0[..., 0, :]) * vw[..., 1:]
        outside = ((points.detach() - q0) * normal).sum(-1) > 0
    f = faces[tri]                                                              # (B, N, 3)
    a, b, c = (vertices[bidx[..., 0], f[..., i]] for i in range(3))
    qb = a + (b - a) * vw[..., :1] + (c - a) * vw[..., 1:]
    d2 = ((qb - points) ** 2).sum(-1)
    return SurfaceHit(d2, qb, outside)
