"""The batched fit: B problems (people x hypotheses x frames) as one tensor problem.

:func:`fit_batch` runs the camera stage and the annealing stages of :class:`FitConfig` on a
:class:`~smplify.fitting.problem.FitProblem` and returns a :class:`BatchFit`. Problems are grouped
in *units* of ``group_size`` consecutive problems (unit ``u`` holds problems ``u*M .. u*M+M-1``): a
unit is one independent optimisation problem for the batched L-BFGS (its own line search and
stopping test). With ``group_size=1`` (images) every problem is a unit. The video fitter uses
``M`` = frames of a window and ``share_shape=True`` (one shape per unit).

A stage's energy is the sum of the registered terms its ``weights`` name
(:mod:`smplify.fitting.objective`), evaluated on whole units, unit-major (so ``.view(A, M, ...)``
gives frames per unit). Shape parameters live in a bounded parametrisation
(``low + (high - low) * sigmoid(u)`` for finite bounds), so the optimiser never leaves the
model's valid range.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence

import roma
import torch

from smplify.body.base import BodyOutput
from smplify.errors import ConfigError
from smplify.fitting.config import FitConfig, StageConfig
from smplify.fitting.objective import Evaluation, PriorSet, stage_terms
from smplify.fitting.optimizer import energy_and_grad, lbfgs_batched
from smplify.fitting.blocks import block_scales, sub_blocks
from smplify.fitting.problem import FitProblem

__all__ = ["FitProblem", "BatchFit", "fit_batch", "stage_energy", "BLOCKS"]

#: The parameter blocks a stage may free; ``face_units (B, E)`` only for bodies with face units
#: (the hands-face anny), whose problems' ``init`` holds them. ``hand_pose`` (the hand bones'
#: rows of ``pose``, :mod:`smplify.fitting.blocks`) is a sub-block: freed alone, the rest of
#: ``pose`` stays fixed.
BLOCKS = ("pose", "shape", "global_orient", "transl", "face_units")


@dataclasses.dataclass
class BatchFit:
    """Result of :func:`fit_batch`.

    Attributes:
        params: ``pose, shape, global_orient, transl`` (and ``face_units`` where the problems
            have them) of every problem ``(B, ...)``.
        unit_energy: ``(U,)`` final objective per unit (last stage's weights).
        timings: stage name -> seconds.
        iterations: stage name -> ``(U,)`` iterations.
        evaluations: stage name -> energy evaluations (batched calls).
    """

    params: dict
    unit_energy: torch.Tensor
    timings: dict
    iterations: dict
    evaluations: dict


class _Params:
    """Raw (optimiser) parameters and their mapping to model parameters."""

    def __init__(self, body, prob: FitProblem, priors: PriorSet, latent: bool,
                 fixed_shape: Sequence[str] | None = None, cfg: FitConfig | None = None):
        self.body, self.prob, self.priors, self.latent = body, prob, priors, latent
        self.M = prob.group_size
        self.U = prob.batch // self.M
        self.all_members = torch.arange(prob.batch)
        lo, hi = body.shape_low.float(), body.shape_high.float()
        self.bounded = torch.isfinite(lo) & torch.isfinite(hi)
        self.lo = torch.where(self.bounded, lo, torch.zeros_like(lo))
        self.rng = torch.where(self.bounded, hi - lo, torch.ones_like(lo))
        init = prob.init
        shape = init["shape"].float()
        if prob.share_shape:
            shape = shape.view(self.U, self.M, -1)[:, 0]
        if fixed_shape is None:
            fixed_shape = tuple(getattr(body, "default_fixed_shape", ()))
        unknown = sorted(set(fixed_shape) - set(body.shape_names))
        if unknown:
            raise ConfigError(f"fixed_shape: {', '.join(unknown)} not among this body model's shape "
                              f"parameters ({', '.join(body.shape_names)})")
        # shape parameters held at their starting value (rows as raw["shape"])
        self.fixed = torch.tensor([n in fixed_shape for n in body.shape_names])
        self.any_fixed = bool(self.fixed.any())
        self.shape0 = shape.clone()
        frac = ((shape - self.lo) / self.rng).clamp(1e-4, 1 - 1e-4)
        u = torch.where(self.bounded, torch.log(frac) - torch.log1p(-frac), shape)
        pose = init["pose"].float()
        if latent:
            vae = priors.latent
            enc = getattr(vae, "encode", None)
            pose = enc(pose) if enc is not None else torch.zeros(pose.shape[0], int(getattr(vae, "latent_dim", 32)))
            if isinstance(pose, tuple):
                pose = pose[0]
            pose = pose.detach()
        self.raw = {"pose": pose.clone(), "shape": u.clone(),
                    "global_orient": init["global_orient"].float().clone(),
                    "transl": init["transl"].float().clone()}
        if "face_units" in init:
            self.raw["face_units"] = init["face_units"].float().clone()
        self.blocks = tuple(n for n in BLOCKS if n in self.raw)
        # sub-blocks a stage may free alone: block -> ((sub-block name, rows), ...)
        self.sub_of = {} if latent else sub_blocks(body)
        # the optimiser's variables are value / scale (smplify.fitting.blocks)
        self.scales = {k: v for k, v in (block_scales(body, cfg) if cfg else {}).items()
                       if not (latent and k == "pose")}
        self.scales = {k: v for k, v in self.scales.items() if k in self.raw}  # face_units: only when given
        for n, sc in self.scales.items():
            self.raw[n] = self.raw[n] / sc

    def shape_of(self, u):
        return torch.where(self.bounded, self.lo + self.rng * torch.sigmoid(u), u)

    def _rows(self, name, idx, members):
        return idx if (name == "shape" and self.prob.share_shape) else members

    def _parts(self, free) -> list[tuple[str, torch.Tensor | None]]:
        """What ``x`` holds, in order: ``(block, None)`` for a free block, ``(block, rows)`` for a
        free sub-block (``hand_pose``: the hand bones' rows of ``pose``) of a block held fixed;
        several free sub-blocks of one block: the union of their rows."""
        out = []
        for n in self.blocks:
            if n in free:
                out.append((n, None))
                continue
            rows = [r for sub, r in self.sub_of.get(n, ()) if sub in free]
            if len(rows) == 1:
                out.append((n, rows[0]))
            elif rows:
                out.append((n, torch.unique(torch.cat(rows))))
        return out

    def free(self, optimize) -> tuple[str, ...]:
        """The blocks and sub-blocks of ``optimize`` this problem has."""
        names = (*self.blocks, *(sub for subs in self.sub_of.values() for sub, _ in subs))
        return tuple(n for n in names if n in optimize)

    def pack(self, free) -> torch.Tensor:
        parts = [(self.raw[n] if r is None else self.raw[n][:, r]).reshape(self.U, -1) for n, r in self._parts(free)]
        return torch.cat(parts, 1)

    def unpack_into_raw(self, x, free) -> None:
        off = 0
        for n, r in self._parts(free):
            t = self.raw[n] if r is None else self.raw[n][:, r]
            size = t[0].numel() * (1 if (n == "shape" and self.prob.share_shape) else self.M)
            v = x[:, off:off + size].reshape(t.shape).detach()
            if r is None:
                self.raw[n] = v.clone()
            else:
                self.raw[n] = self.raw[n].clone()
                self.raw[n][:, r] = v
            off += size

    def model(self, x, free, idx):
        """Model parameters of units ``idx`` (``(A,)``) with free blocks from ``x`` ``(A, n)``."""
        M = self.M
        members = idx if M == 1 else (idx[:, None] * M + torch.arange(M, device=idx.device)).reshape(-1)
        vals, off = {n: None for n in self.blocks}, 0
        for n, r in self._parts(free):
            base = self.raw[n]
            rows = self._rows(n, idx, members)
            if r is None:
                size = base[0].numel() * (1 if rows is idx else M)
                v = x[:, off:off + size].reshape(len(rows), *base.shape[1:])
            else:
                size = base[0, r].numel() * M
                v = base[rows].clone()
                v[:, r] = x[:, off:off + size].reshape(len(rows), len(r), *base.shape[2:])
            off += size
            vals[n] = v
        for n in self.blocks:
            v = self.raw[n][self._rows(n, idx, members)] if vals[n] is None else vals[n]
            vals[n] = v * self.scales[n] if n in self.scales else v
        shape = self.shape_of(vals["shape"])
        if self.any_fixed:
            shape = torch.where(self.fixed, self.shape0[self._rows("shape", idx, members)], shape)
        if self.prob.share_shape:
            shape = shape.repeat_interleave(M, 0)
        z = vals["pose"] if self.latent else None
        pose = self.priors.latent.decode(z).reshape(len(members), -1, 3) if self.latent else vals["pose"]
        p = {"pose": pose, "shape": shape, "global_orient": vals["global_orient"], "transl": vals["transl"]}
        if "face_units" in vals:
            p["face_units"] = vals["face_units"]
        return members, p, z

    @staticmethod
    def extra(p) -> dict:
        """The body call's keyword arguments beyond the four basic blocks (``face_units``)."""
        return {"face_units": p["face_units"]} if "face_units" in p else {}


#: The camera stage moves each body rigidly (pose and shape fixed): pose it once, without
#: ``global_orient`` and ``transl``, and rotate and translate its points per evaluation
#: (``R (X - root) + root + transl``, the convention of :mod:`smplify.body.base`) instead of
#: running the body model every evaluation. Off only to test the two against each other.
RIGID_CAMERA_STAGE = True


def _rigid_rest(body, P: _Params, layout: str):
    """Keypoints and joints of every problem member at zero ``global_orient`` and ``transl``,
    relative to the root joint, and the root: ``(kp (B, K, 3), joints (B, J, 3), root (B, 1, 3),
    keypoint_valid, layout)``."""
    with torch.no_grad():
        _, p, _ = P.model(torch.zeros(P.U, 0), (), torch.arange(P.U))
        zero = torch.zeros_like(p["transl"])
        out = body(p["pose"], p["shape"], zero, zero, layout=layout, **P.extra(p))
        root = out.joints[:, :1]
        return out.keypoints - root, out.joints - root, root, out.keypoint_valid, out.layout


def _rigid_move(rigid, members: torch.Tensor, global_orient: torch.Tensor, transl: torch.Tensor) -> BodyOutput:
    """The :func:`_rigid_rest` bodies of ``members`` turned by ``global_orient`` ``(A, 3)`` about
    their root and moved by ``transl`` ``(A, 3)``."""
    kp0, j0, root, valid, layout = rigid
    Rt = roma.rotvec_to_rotmat(global_orient).transpose(-1, -2)
    t = root[members] + transl[:, None]
    return BodyOutput(joints=j0[members] @ Rt + t, keypoints=kp0[members] @ Rt + t, vertices=None,
                      layout=layout, keypoint_valid=valid)


class _Gathered(Mapping):
    """The rows ``members`` of every data entry, each gathered when first read."""

    def __init__(self, data: Mapping[str, torch.Tensor], members: torch.Tensor):
        self._data, self._members, self._rows = data, members, {}

    def __getitem__(self, key: str) -> torch.Tensor:
        if key not in self._rows:
            self._rows[key] = self._data[key][self._members]
        return self._rows[key]

    def __contains__(self, key) -> bool:
        return key in self._data

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)


def _stage_energy(body, P: _Params, stage: StageConfig, cfg: FitConfig, free):
    """``energy(x, idx, joints_sink=None) -> (A,)``: the stage's objective of units ``idx`` with
    the free blocks ``x`` (``(A, n)``); ``joints_sink`` (a list) receives the posed joints."""
    prob = P.prob
    active, prepared, needs = stage_terms(P.priors, stage, cfg, prob, free)
    data = {**prob.data, **prepared}
    vertices = "vertices" in needs
    rigid = _rigid_rest(body, P, prob.layout) if RIGID_CAMERA_STAGE and not vertices and \
        set(stage.optimize) <= {"global_orient", "transl"} else None

    def rows(members):
        """The problems' data for ``members``: as they are for the whole batch in order (most
        evaluations), gathered otherwise (each row on first use: a term reads a few)."""
        if len(members) == prob.batch and bool((members == P.all_members).all()):
            return data
        return _Gathered(data, members)

    def energy(x, idx, joints_sink=None):
        members, p, z = P.model(x, free, idx)
        if rigid is not None:  # pose and shape fixed: the body moves rigidly
            out = _rigid_move(rigid, members, p["global_orient"], p["transl"])
        else:
            out = body(p["pose"], p["shape"], p["global_orient"], p["transl"], layout=prob.layout,
                       vertices=vertices, **P.extra(p))
        if joints_sink is not None:
            joints_sink.append(out.joints)
        ev = Evaluation(p, out, rows(members), z, stage, cfg, P.M)
        e = None
        for term, w in active:
            t = term.energy(ev, w)
            e = t if e is None else e + t
        if e is None:
            e = torch.zeros(len(members))
        return e.view(len(idx), P.M).sum(1)

    return energy


def fit_batch(body, prob: FitProblem, cfg: FitConfig, priors: PriorSet, *,
              stages: Sequence[StageConfig] | None = None) -> BatchFit:
    """Fit every problem of ``prob``: camera stage, then the annealing ``stages`` (default ``cfg.stages``).

    Returns:
        :class:`BatchFit` with the final parameters and per-unit energies.
    """
    if prob.batch % prob.group_size:
        raise ValueError(f"batch {prob.batch} is not a multiple of group_size {prob.group_size}")
    latent = cfg.priors.pose_space == "vae_latent"
    P = _Params(body, prob, priors, latent, cfg.fixed_shape, cfg)
    oc = cfg.optimizer
    timings, iters, evals = {}, {}, {}
    plan = [cfg.camera.as_stage()] if cfg.camera.enabled else []
    plan += list(stages if stages is not None else cfg.stages)
    f = torch.zeros(P.U)
    for stage in plan:
        t0 = time.perf_counter()
        free = P.free(stage.optimize)
        fn = energy_and_grad(_stage_energy(body, P, stage, cfg, free))
        x0 = P.pack(free)
        x, f, st = lbfgs_batched(fn, x0, max_iters=stage.max_iters, history=oc.history,
                                 ftol=oc.ftol if stage.ftol is None else stage.ftol,
                                 gtol=oc.gtol, max_linesearch=oc.max_linesearch, max_step=oc.max_step,
                                 min_iters=oc.min_iters, ftol_iters=oc.ftol_iters)
        P.unpack_into_raw(x, free)
        timings[stage.name] = time.perf_counter() - t0
        iters[stage.name] = st.iterations
        evals[stage.name] = st.evaluations
    with torch.no_grad():
        idx = torch.arange(P.U)
        _, params, _ = P.model(torch.zeros(P.U, 0), (), idx)
    return BatchFit({k: v.detach() for k, v in params.items()}, f.detach(), timings, iters, evals)


def stage_energy(body, prob: FitProblem, cfg: FitConfig, priors: PriorSet, stage: StageConfig, *,
                 chunk: int = 4096, return_joints: bool = False) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """``(U,)`` energy of every unit of ``prob`` at its ``init`` parameters under ``stage``'s
    weights (no optimisation), evaluated ``chunk`` units at a time; with ``return_joints`` also
    the ``(B, J, 3)`` posed joints (metres) of that same evaluation."""
    P = _Params(body, prob, priors, cfg.priors.pose_space == "vae_latent", cfg.fixed_shape, cfg)
    fn = _stage_energy(body, P, stage, cfg, ())
    out, joints = [], []
    with torch.no_grad():
        for a in range(0, P.U, chunk):
            idx = torch.arange(a, min(a + chunk, P.U))
            out.append(fn(torch.zeros(len(idx), 0), idx, joints))
    energy = torch.cat(out)
    return (energy, torch.cat(joints)) if return_joints else energy
