"""Forward kinematics of a bone tree from axis-angle rotations, with a hand-written backward.

A fit evaluates the body about a hundred times, and on a CPU each evaluation's cost is the number
of tensor operations, not their size: autograd's backward of a per-depth loop and of the rotation
conversion is about 900 small operations for a 31-bone tree. :func:`tree_kinematics` computes
the same values with one autograd node of about 80 operations forward and 50 backward, whatever
the tree's depth:

- forward, the chain products ``X_c = K_root ... K_p K_c`` by pointer doubling: each step
  composes every bone with the product held by its ``2^k``-th ancestor, so a tree ``d`` bones
  deep takes ``ceil(log2(d))`` batched matrix products (4 for anny's 10 levels) instead of
  ``d - 1``;
- backward, a subtree sum (one matmul, see ``_TreeFK``).

The rotations are roma's (:func:`roma.rotvec_to_rotmat`, the exponential map ``R = exp([v]x)``);
their gradient uses the exponential map's right Jacobian (e.g. Sola et al., "A micro Lie theory
for state estimation in robotics", 2018, eq. 143): ``exp([v + d]x) ~ exp([v]x) exp([J_r(v) d]x)``
with ``J_r(v) = I - (1 - cos t) / t^2 [v]x + (t - sin t) / t^3 [v]x^2``, ``t = |v|``, so a
gradient ``A`` on ``R`` becomes ``J_r(v)^T vee(R^T A - A^T R)`` on ``v``.

The values equal :func:`smplify.body.lbs.forward_kinematics`'s (tested, with its gradients by
autograd).

Conventions: bone ``c`` with parent ``p`` is posed by
``G_c = G_p D_c`` and ``w_c = G_p o_c + w_p``, where ``D_c = exp([v_c]x)`` is its local rotation and
``o_c`` its rest offset from the parent's head (metres); the root has ``G_0 = D_0``, ``w_0 = o_0``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

__all__ = ["TreePlan", "tree_kinematics", "rotvec_grad"]


def _rotmat(v: torch.Tensor) -> torch.Tensor:
    import roma  # imported on first use: roma's import pulls in torch._dynamo (~0.9 s)

    return roma.rotvec_to_rotmat(v)


def _rotvec_grad_of(v: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
    """Gradient on ``v`` ``(N, 3)`` given ``A = R^T gR`` ``(N, 3, 3)`` (see :func:`rotvec_grad`)."""
    w = (A - A.transpose(-1, -2)).reshape(-1, 9)[:, (7, 2, 3)]   # vee(A - A^T)
    t2 = (v * v).sum(-1, keepdim=True)
    small = t2 < 1e-6
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = t2s.sqrt()
    # J_r^T = I + a [v]x + b [v]x^2, with the Taylor series near 0
    a = torch.where(small, 0.5 - t2 / 24.0, (1.0 - torch.cos(t)) / t2s)
    b = torch.where(small, 1.0 / 6.0 - t2 / 120.0, (t - torch.sin(t)) / (t2s * t))
    vw = torch.linalg.cross(v, w)
    return w + a * vw + b * torch.linalg.cross(v, vw)


def rotvec_grad(v: torch.Tensor, R: torch.Tensor, gR: torch.Tensor) -> torch.Tensor:
    """Gradient on rotation vectors ``v`` ``(N, 3)`` from a gradient ``gR`` ``(N, 3, 3)`` on
    their matrices ``R = exp([v]x)`` ``(N, 3, 3)`` (right Jacobian, see the module doc)."""
    return _rotvec_grad_of(v, R.transpose(-1, -2) @ gR)


@dataclasses.dataclass(frozen=True)
class TreePlan:
    """A bone tree arranged for :func:`tree_kinematics` (build it once with :meth:`from_parents`).

    Attributes:
        parent: ``(J,)`` long, each bone's parent; ``J`` for the root (the index of an identity
            appended after the bones).
        ancestors: one ``(J,)`` long per pointer-doubling step ``k = 0, 1, ...``: each bone's
            ``2^k``-th ancestor, ``J`` where there is none; as many steps as reach the root from
            the deepest bone.
        subtree: ``(J, J)`` float, ``subtree[c, k] = 1`` when bone ``k`` is ``c`` or below it.
    """

    parent: torch.Tensor
    ancestors: tuple[torch.Tensor, ...]
    subtree: torch.Tensor

    @classmethod
    def from_parents(cls, parents) -> "TreePlan":
        """Plan of a tree given by ``parents`` (``(J,)`` ints, ``-1`` for the root at 0, every
        parent before its child)."""
        parents = np.array(parents, dtype=np.int64)
        J = len(parents)
        up = np.where(parents < 0, J, parents)
        sub = torch.zeros(J, J)
        for k in range(J):
            b = k
            while b >= 0:
                sub[b, k] = 1.0
                b = int(parents[b])
        steps, anc = [], up
        while (anc < J).any():
            steps.append(torch.from_numpy(anc.copy()))
            anc = np.append(anc, J)[anc]   # the ancestor's ancestor: twice as far up
        return cls(torch.from_numpy(up.copy()), tuple(steps), sub)

    def to(self, device) -> "TreePlan":
        """The same plan on ``device``."""
        return TreePlan(self.parent.to(device), tuple(a.to(device) for a in self.ancestors),
                        self.subtree.to(device))


class _TreeFK(torch.autograd.Function):
    # Batch-major ``(B, J, ...)`` in bone order throughout. Forward: homogeneous poses
    # ``K_c = [[D_c, o_c], [0, 1]]`` and pointer doubling, ``X_c <- X_a X_c`` with ``a`` the
    # bone's ``2^k``-th ancestor at step ``k`` (an identity past the root).
    #
    # Backward without walking the tree: with ``gX_c`` the total gradient on ``X_c`` (its own plus
    # what its children pass up, ``gX_k K_k^T``), ``Psi_c = gX_c X_c^T`` obeys
    # ``Psi_c = psi_c + sum_children Psi_k`` (as ``K_k^T X_c^T = X_k^T``), where ``psi_c`` uses the
    # direct gradient only. So ``Psi`` is a subtree sum (one matmul with ``plan.subtree``). Its
    # top rows are ``[gG G^T + gw w^T, gw]`` with ``gG, gw`` the total gradients on ``G_c, w_c``.
    # They give ``D_c^T dL/dD_c = G_c^T gG`` (``G_c = G_p D_c``, ``G`` orthonormal) for the
    # rotation's gradient and ``G_p^T gw`` for the offset's.
    @staticmethod
    def forward(ctx, rotvec, offsets, plan):
        B, J = rotvec.shape[:2]
        v = rotvec.reshape(B * J, 3)
        D = _rotmat(v).view(B, J, 3, 3)
        bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=D.dtype, device=D.device).expand(B, J, 1, 4)
        X = torch.cat([torch.cat([D, offsets.unsqueeze(-1)], -1), bottom], -2)   # (B, J, 4, 4)
        if plan.ancestors:
            eye = torch.eye(4, dtype=D.dtype, device=D.device).expand(B, 1, 4, 4)
            for anc in plan.ancestors:
                X = torch.cat([X, eye], 1).index_select(1, anc) @ X
        G, w = X[..., :3, :3].contiguous(), X[..., :3, 3].contiguous()
        ctx.save_for_backward(v, G, w)
        ctx.plan = plan
        return G, w

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gG, gw):
        v, G, w = ctx.saved_tensors
        plan = ctx.plan
        B, J = G.shape[:2]
        gG = torch.zeros_like(G) if gG is None else gG
        gw = torch.zeros_like(w) if gw is None else gw
        top = gG @ G.transpose(-1, -2) + gw.unsqueeze(-1) * w.unsqueeze(-2)        # direct psi
        Psi = plan.subtree.to(G.dtype) @ torch.cat([top.reshape(B, J, 9), gw], -1)  # (B, J, 12)
        gw_all = Psi[..., 9:]                                                        # total on w
        M = Psi[..., :9].reshape(B, J, 3, 3) - gw_all.unsqueeze(-1) * w.unsqueeze(-2)  # gG_all G^T
        gv = _rotvec_grad_of(v, (G.transpose(-1, -2) @ M @ G).reshape(B * J, 3, 3)).view(B, J, 3)
        eye = torch.eye(3, dtype=G.dtype, device=G.device).expand(B, 1, 3, 3)
        Gp = torch.cat([G, eye], 1).index_select(1, plan.parent)                    # parents' G
        go = (gw_all.unsqueeze(-2) @ Gp).squeeze(-2)                                 # G_p^T gw
        return gv, go, None


def tree_kinematics(rotvec: torch.Tensor, offsets: torch.Tensor, plan: TreePlan
                    ) -> tuple[torch.Tensor, torch.Tensor]:
    """Posed bone rotations and heads of a tree (see the module doc).

    Args:
        rotvec: ``(B, J, 3)`` local axis-angle rotations (radians), bone order (root 0).
        offsets: ``(B, J, 3)`` rest offsets ``o_c`` from the parent's head (metres), bone order;
            ``offsets[:, 0]`` is the root's posed position.
        plan: :meth:`TreePlan.from_parents` of the tree.

    Returns:
        ``(G (B, J, 3, 3), w (B, J, 3))``: world rotations and posed heads, bone order.
    """
    dt = torch.promote_types(rotvec.dtype, offsets.dtype)
    rotvec, offsets = rotvec.to(dt), offsets.to(dt)
    if plan.parent.device != rotvec.device:
        plan = plan.to(rotvec.device)
    return _TreeFK.apply(rotvec, offsets, plan)
