"""The optimiser's variables of a registration: blocks of body parameters packed per problem.

A *unit* is one independent problem of :func:`smplify.fitting.optimizer.lbfgs_batched`: one scan
hypothesis, or a whole sequence (``frames`` bodies sharing one shape). Shape parameters with
finite bounds live as ``low + (high - low) * sigmoid(u)`` so the optimiser never leaves the model's
valid range; ``offsets`` (SMPL+D, ``(V, 3)`` per unit, metres, rest pose) and the blocks a stage
does not free stay as they are.
"""

from __future__ import annotations

import torch

__all__ = ["BLOCKS", "ScanParams"]

BLOCKS = ("pose", "shape", "global_orient", "transl", "offsets")


class ScanParams:
    """Body parameters of ``U`` units of ``frames`` bodies each.

    Args:
        body: the body model (its shape bounds).
        init: ``pose (U*T, J-1, 3)``, ``shape (U, S)`` (one per unit), ``global_orient (U*T, 3)``,
            ``transl (U*T, 3)``, optional ``offsets (U, V, 3)``.
        frames: ``T`` bodies per unit.
        fixed_shape: shape parameter names held at their start.
    """

    def __init__(self, body, init: dict, frames: int = 1, fixed_shape: tuple[str, ...] = ()):
        self.T = frames
        self.U = init["shape"].shape[0]
        lo, hi = body.shape_low.float(), body.shape_high.float()
        self.bounded = torch.isfinite(lo) & torch.isfinite(hi)
        self.lo = torch.where(self.bounded, lo, torch.zeros_like(lo))
        self.rng = torch.where(self.bounded, hi - lo, torch.ones_like(lo))
        self.fixed = torch.tensor([n in fixed_shape for n in body.shape_names])
        shape = init["shape"].float()
        self.shape0 = shape.clone()
        frac = ((shape - self.lo) / self.rng).clamp(1e-4, 1 - 1e-4)
        u = torch.where(self.bounded, torch.log(frac) - torch.log1p(-frac), shape)
        self.raw = {"pose": init["pose"].float().clone(), "shape": u,
                    "global_orient": init["global_orient"].float().clone(),
                    "transl": init["transl"].float().clone()}
        if init.get("offsets") is not None:
            self.raw["offsets"] = init["offsets"].float().clone()

    def shape_of(self, u: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        s = torch.where(self.bounded, self.lo + self.rng * torch.sigmoid(u), u)
        return torch.where(self.fixed, self.shape0[rows], s) if bool(self.fixed.any()) else s

    def _per_unit(self, name: str) -> int:
        return 1 if name in ("shape", "offsets") else self.T

    def pack(self, free) -> torch.Tensor:
        """``(U, n)`` the free blocks of every unit."""
        return torch.cat([self.raw[n].reshape(self.U, -1) for n in BLOCKS if n in free], 1)

    def unpack(self, x: torch.Tensor, free) -> None:
        """Store ``x`` ``(U, n)`` back into the free blocks."""
        off = 0
        for n in BLOCKS:
            if n in free:
                t = self.raw[n]
                size = t[0].numel() * self._per_unit(n)
                self.raw[n] = x[:, off:off + size].reshape(t.shape).detach().clone()
                off += size

    def model(self, x: torch.Tensor, free, idx: torch.Tensor) -> dict:
        """Body parameters of units ``idx`` ``(A,)``, free blocks from ``x`` ``(A, n)``: ``pose
        (A*T, J-1, 3)``, ``shape (A*T, S)``, ``global_orient``, ``transl`` ``(A*T, 3)``, ``offsets
        (A*T, V, 3)`` or ``None``."""
        T, A = self.T, len(idx)
        members = (idx[:, None] * T + torch.arange(T)).reshape(-1)
        vals, off = {}, 0
        for n in BLOCKS:
            if n not in self.raw:
                vals[n] = None
                continue
            rows = idx if self._per_unit(n) == 1 else members
            base = self.raw[n]
            if n in free:
                size = base[0].numel() * self._per_unit(n)
                vals[n] = x[:, off:off + size].reshape(len(rows), *base.shape[1:])
                off += size
            else:
                vals[n] = base[rows]
        shape = self.shape_of(vals["shape"], idx)
        out = {"pose": vals["pose"], "shape": shape.repeat_interleave(T, 0) if T > 1 else shape,
               "global_orient": vals["global_orient"], "transl": vals["transl"], "offsets": None}
        if vals["offsets"] is not None:
            out["offsets"] = vals["offsets"].repeat_interleave(T, 0) if T > 1 else vals["offsets"]
        return out

    def current(self) -> dict:
        """Every unit's parameters now (detached)."""
        with torch.no_grad():
            p = self.model(torch.zeros(self.U, 0), (), torch.arange(self.U))
        return {k: (v.detach().clone() if v is not None else None) for k, v in p.items()}

    def select(self, units: torch.Tensor) -> None:
        """Keep only ``units`` (pruning hypotheses)."""
        members = (units[:, None] * self.T + torch.arange(self.T)).reshape(-1)
        for n, t in self.raw.items():
            self.raw[n] = t[units if self._per_unit(n) == 1 else members].clone()
        self.shape0 = self.shape0[units].clone()
        self.U = len(units)
