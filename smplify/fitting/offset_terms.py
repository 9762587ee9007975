"""The SMPL+D regularisers of per-vertex rest-pose offsets ``D``, ``(B,)`` per problem.

``D`` ``(B, V, 3)`` (metres, the model's rest pose, see
:meth:`smplify.body.base.BodyModel.forward`'s ``rest_offsets``) adds clothing, hair and detail
to the body. Two terms keep the result a body that can be re-posed:

- :func:`coupling_energy`: the offset mesh stays close to the model (``mean |D|^2``), so the body
  underneath keeps explaining the scan and ``D`` holds only what the model cannot;
- :func:`laplacian_energy`: the offsets are smooth over the mesh (``mean |L D|^2`` with the
  uniform graph Laplacian ``L = I - A / deg``), so they cannot fold the surface or spike to
  single noisy points.

Both in centimetres squared.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import torch

__all__ = ["uniform_laplacian", "coupling_energy", "laplacian_energy", "sparse_product"]

_CM2 = 100.0 * 100.0


def uniform_laplacian(faces: np.ndarray, num_vertices: int) -> sp.csr_matrix:
    """``(V, V)`` sparse float32 ``I - A / deg`` of the mesh's edge graph (scipy CSR)."""
    f = np.asarray(faces, np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    A = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(num_vertices, num_vertices)).tocsr()
    A.data[:] = 1.0                       # each edge once, whatever its number of faces
    deg = np.asarray(A.sum(1)).ravel()
    inv = np.where(deg > 0, 1.0 / np.maximum(deg, 1), 0.0)
    L = (sp.eye(num_vertices) - sp.diags(inv) @ A).tocsr().astype(np.float32)
    L.sort_indices()
    return L


class _SparseProduct(torch.autograd.Function):
    """``L @ X`` for a fixed scipy matrix ``L`` ``(V, V)`` and ``X`` ``(V, C)``: scipy's CSR
    product (its backward ``L^T @ G``, a CSC view), about 10x faster than torch's sparse ``mm`` on the CPU."""

    @staticmethod
    def forward(ctx, x, L):
        ctx.L = L
        return torch.from_numpy(np.ascontiguousarray(L @ x.detach().numpy()))

    @staticmethod
    def backward(ctx, g):
        return torch.from_numpy(np.ascontiguousarray(ctx.L.T @ g.numpy())), None


def sparse_product(matrix: sp.csr_matrix, x: torch.Tensor) -> torch.Tensor:
    """``matrix @ x`` with its gradient: ``matrix`` ``(R, V)`` fixed scipy CSR, ``x`` ``(V, C)`` float32."""
    return _SparseProduct.apply(x, matrix)


def coupling_energy(offsets: torch.Tensor) -> torch.Tensor:
    """``mean_v |D_v|^2`` in cm^2: ``(B, V, 3) -> (B,)``."""
    return (offsets * offsets).sum(-1).mean(-1) * _CM2


def laplacian_energy(offsets: torch.Tensor, laplacian: sp.csr_matrix) -> torch.Tensor:
    """``mean_v |(L D)_v|^2`` in cm^2: ``(B, V, 3) -> (B,)``; ``laplacian`` ``(V, V)``
    (:func:`uniform_laplacian`)."""
    B, V, _ = offsets.shape
    flat = offsets.permute(1, 0, 2).reshape(V, B * 3).to(torch.float32)
    ld = _SparseProduct.apply(flat, laplacian).to(offsets.dtype).reshape(V, B, 3).permute(1, 0, 2)
    return (ld * ld).sum(-1).mean(-1) * _CM2
