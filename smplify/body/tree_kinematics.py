"""Forward kinematics of a bone tree from axis-angle rotations, with a hand-written backward.

A fit evaluates the body about a hundred times, and on a CPU each evaluation's cost is the number
of tensor operations, not their size: autograd's backward of the per-depth loop and of the
rotation conversion is about 900 small operations for a 31-bone tree. :func:`tree_kinematics`
computes the same values with one autograd node whose backward is about 20 operations whatever
the tree's depth (a subtree sum, see ``_TreeFK``).

The rotations are roma's (:func:`roma.rotvec_to_rotmat`, the exponential map ``R = exp([v]x)``);
their gradient uses the exponential map's right Jacobian (e.g. Sola et al., "A micro Lie theory
for state estimation in robotics", 2018, eq. 143): ``exp([v + d]x) ~ exp([v]x) exp([J_r(v) d]x)``
with ``J_r(v) = I - (1 - cos t) / t^2 [v]x + (t - sin t) / t^3 [v]x^2``, ``t = |v|``, so a gradient
``A`` on ``R`` becomes ``J_r(v)^T vee(R^T A - A^T R)`` on ``v``.

The tree's levels are :func:`smplify.body.lbs.kinematic_levels`'s; the values equal
:func:`smplify.body.lbs.forward_kinematics`'s (tested, with its gradients by autograd).

Conventions: bone ``c`` with parent ``p`` is posed by
``G_c = G_p D_c`` and ``w_c = G_p o_c + w_p``, where ``D_c = exp([v_c]x)`` is its local rotation and
``o_c`` its rest offset from the parent's head (metres); the root has ``G_0 = D_0``, ``w_0 = o_0``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from smplify.body.lbs import KinematicPlan, kinematic_levels

__all__ = ["TreePlan", "tree_kinematics", "rotvec_grad"]


def _rotmat(v: torch.Tensor) -> torch.Tensor:
    import roma  # imported on first use: roma's import pulls in torch._dynamo (~0.9 s)

    return roma.rotvec_to_rotmat(v)


def rotvec_grad(v: torch.Tensor, R: torch.Tensor, gR: torch.Tensor) -> torch.Tensor:
    """Gradient on rotation vectors ``v`` ``(..., 3)`` from a gradient ``gR`` ``(..., 3, 3)`` on
    their matrices ``R = exp([v]x)`` ``(..., 3, 3)`` (right Jacobian, see the module doc)."""
    A = R.transpose(-1, -2) @ gR
    w = torch.stack([A[..., 2, 1] - A[..., 1, 2], A[..., 0, 2] - A[..., 2, 0], A[..., 1, 0] - A[..., 0, 1]], -1)
    t2 = (v * v).sum(-1, keepdim=True)
    small = t2 < 1e-6
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = t2s.sqrt()
    # J_r^T = I + a [v]x + b [v]x^2, with the Taylor series near 0
    a = torch.where(small, 0.5 - t2 / 24.0, (1.0 - torch.cos(t)) / t2s)
    b = torch.where(small, 1.0 / 6.0 - t2 / 120.0, (t - torch.sin(t)) / (t2s * t))
    vw = torch.linalg.cross(v, w)
    return w + a * vw + b * torch.linalg.cross(v, vw)


@dataclasses.dataclass(frozen=True)
class TreePlan:
    """A bone tree arranged for :func:`tree_kinematics` (build it once with :meth:`from_parents`).

    Attributes:
        levels: :func:`~smplify.body.lbs.kinematic_levels` of the tree (``order``, ``inverse``,
            each depth's ``bounds`` in ``order`` and its bones' ``parent_pos`` in the previous
            depth's block), as long tensors.
        parent: ``(J - 1,)`` long, the depth-order position of the parent of positions ``1..J-1``.
        subtree: ``(J, J)`` float, ``subtree[c, k] = 1`` when position ``k`` is ``c`` or below it.
    """

    levels: KinematicPlan
    parent: torch.Tensor
    subtree: torch.Tensor

    @classmethod
    def from_parents(cls, parents) -> "TreePlan":
        """Plan of a tree given by ``parents`` (``(J,)`` ints, ``-1`` for the root at 0, every
        parent before its child)."""
        parents = np.array(parents, dtype=np.int64)  # a writable copy (the plan's tensors share it)
        plan = kinematic_levels(parents).to("cpu")
        order = plan.order.tolist()
        pos_of = {b: i for i, b in enumerate(order)}
        sub = torch.zeros(len(order), len(order))
        for k, b in enumerate(order):
            while b >= 0:
                sub[pos_of[b], k] = 1.0
                b = int(parents[b])
        parent = torch.tensor([pos_of[int(parents[b])] for b in order[1:]], dtype=torch.long)
        return cls(plan, parent, sub)

    def to(self, device) -> "TreePlan":
        """The same plan on ``device``."""
        return TreePlan(self.levels.to(device), self.parent.to(device), self.subtree.to(device))


class _TreeFK(torch.autograd.Function):
    # Inside, everything is bone-major in depth order, ``(J, B, ...)`` contiguous, so a level is a
    # contiguous block and each step is one ``bmm`` of homogeneous poses ``X_c = X_p K_c`` with
    # ``K_c = [[D_c, o_c], [0, 1]]``.
    #
    # Backward without walking the tree: with ``gX_c`` the total gradient on ``X_c`` (its own plus
    # what its children pass up, ``gX_k K_k^T``), ``Psi_c = gX_c X_c^T`` obeys
    # ``Psi_c = psi_c + sum_children Psi_k`` (as ``K_k^T X_c^T = X_k^T``), where ``psi_c`` uses the
    # direct gradient only. So ``Psi`` is a subtree sum (one matmul with ``plan.subtree``), then
    # ``gX_c = Psi_c X_c^-T`` and ``dL/dK_c = X_p^T gX_c``.
    @staticmethod
    def forward(ctx, rotvec, offsets, plan):
        B, J = rotvec.shape[:2]
        lv = plan.levels
        v = rotvec.transpose(0, 1).index_select(0, lv.order).reshape(J * B, 3)
        D = _rotmat(v).view(J, B, 3, 3)
        o = offsets.transpose(0, 1).index_select(0, lv.order)
        K = torch.zeros(J, B, 4, 4, dtype=D.dtype, device=D.device)
        K[..., :3, :3] = D
        K[..., :3, 3] = o
        K[..., 3, 3] = 1.0
        X = torch.empty_like(K)
        X[0] = K[0]
        for (a, b), (pa, pb), pos in zip(lv.bounds[1:], lv.bounds[:-1], lv.parent_pos):
            torch.bmm(X[pa:pb].index_select(0, pos).view(-1, 4, 4), K[a:b].view(-1, 4, 4),
                      out=X[a:b].view(-1, 4, 4))
        ctx.save_for_backward(v, D, X)
        ctx.plan = plan
        out = X.index_select(0, lv.inverse).transpose(0, 1)       # (B, J, 4, 4), bone order
        return out[..., :3, :3].contiguous(), out[..., :3, 3].contiguous()

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gG, gw):
        v, D, X = ctx.saved_tensors
        plan = ctx.plan
        J, B = X.shape[:2]
        g = torch.zeros(J, B, 4, 4, dtype=X.dtype, device=X.device)  # direct gradients on X
        if gG is not None:
            g[..., :3, :3] = gG.transpose(0, 1).index_select(0, plan.levels.order)
        if gw is not None:
            g[..., :3, 3] = gw.transpose(0, 1).index_select(0, plan.levels.order)
        Xf = X.view(-1, 4, 4)
        psi = torch.bmm(g.view(-1, 4, 4), Xf.transpose(1, 2)).view(J, -1)
        Psi = (plan.subtree.to(X.dtype) @ psi).view(-1, 4, 4)
        # X^-T = [[G, 0], [-(G^T w)^T, 1]] for X = [[G, w], [0, 1]]
        Xit = torch.zeros_like(Xf)
        Xit[:, :3, :3] = Xf[:, :3, :3]
        Xit[:, 3, :3] = -(Xf[:, :3, 3].unsqueeze(1) @ Xf[:, :3, :3]).squeeze(1)
        Xit[:, 3, 3] = 1.0
        gX = torch.bmm(Psi, Xit).view(J, B, 4, 4)
        gK = torch.empty_like(gX)
        gK[0] = gX[0]
        torch.bmm(X.index_select(0, plan.parent).view(-1, 4, 4).transpose(1, 2), gX[1:].view(-1, 4, 4),
                  out=gK[1:].view(-1, 4, 4))
        gv = rotvec_grad(v, D.view(-1, 3, 3), gK[..., :3, :3].reshape(-1, 3, 3)).view(J, B, 3)
        go = gK[..., :3, 3]
        inv = plan.levels.inverse
        return gv.index_select(0, inv).transpose(0, 1), go.index_select(0, inv).transpose(0, 1), None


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
