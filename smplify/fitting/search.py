"""The hypothesis search, as named steps over a batch of hypotheses.

A search fits ``P`` people, each under ``H`` hypotheses (starting points), as one batch of
problems, person-major. Every step takes the :class:`Hypotheses` and returns the next ones
(a step that is switched off returns them as they are); an image fit is the list of
:func:`smplify.fitting.fitter.fit_selected`:

- :func:`starts`: every person under every yaw of ``HypothesesConfig.yaws_deg``, from the mean pose;
- :func:`retrieval`: joined by corpus poses whose projection looks like the person's 2D;
- :func:`camera`: the camera stage on every hypothesis, the best yaws going on from several poses;
- :func:`early_stages` / :func:`late_stages`: the annealing stages (:func:`fit_stages`, pruning
  hypotheses between stages), split where a limb search runs;
- :func:`depth_search` / :func:`limb_flips`: limb flips in depth after the early stages;
- :func:`final_flips`: the winner's limb flip combinations, refitted by the last stage;
- :func:`polish`: winners stopped at the iteration cap continue to convergence.

Other fits reuse the steps: a video window is :func:`fit_stages` on one unit of frames.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from functools import cached_property

import roma
import torch

from smplify.camera import Camera
from smplify.fitting.config import FitConfig, StageConfig
from smplify.fitting.core import fit_batch, stage_energy
from smplify.fitting.flips import flip_combinations, flip_variants, limb_chains, limb_flip_pairs
from smplify.fitting.init import initial_translation, oriented_rotvec
from smplify.fitting.objective import PriorSet, build_priors
from smplify.fitting.problem import FitProblem, interleave, prepare_problem
from smplify.fitting.retrieval import corpus_bank, mean_pose, pose_inits, retrieve_starts
from smplify.fitting.silhouette_rows import best_build
from smplify.keypoints import Keypoints2D

__all__ = ["Search", "Hypotheses", "Selection", "starts", "retrieval", "camera", "fit_stages", "early_stages",
           "depth_search", "limb_flips", "late_stages", "final_flips", "polish", "selection", "ranked",
           "lowest_per_person", "facing_direction"]


def ranked(energy: torch.Tensor) -> torch.Tensor:
    """``energy`` with every non-finite value (NaN: a diverged fit) as ``+inf``, for ranking."""
    return torch.where(torch.isfinite(energy), energy, torch.full_like(energy, float("inf")))


def facing_direction(global_orient: torch.Tensor) -> torch.Tensor:
    """``(B, 3)`` unit facing direction (the model's ``+z``) in camera coordinates."""
    return roma.rotvec_to_rotmat(global_orient)[..., :, 2]


class Search:
    """What the steps of one search share: the body, the settings (and the camera-less copy
    the fits after the camera stage use), the built terms, the people (and their silhouette
    targets, :mod:`smplify.fitting.silhouette_rows`) and the timings."""

    def __init__(self, body, cfg: FitConfig, priors: PriorSet | None = None,
                 people: Sequence[Keypoints2D] = (), cameras: Sequence[Camera] = (), layout: str | None = None,
                 masks: Sequence | None = None):
        self.body, self.cfg, self.people, self.cameras, self.layout = body, cfg, list(people), list(cameras), layout
        self.masks = None if masks is None else list(masks)  # per person: SilhouetteTarget or None
        self.priors = priors if priors is not None else build_priors(body, cfg.priors)
        self.no_cam = cfg.without_camera()
        self.timings: dict = {}

    @cached_property
    def chains(self) -> list:
        """The limb chains of the depth search (none when it is off)."""
        return limb_chains(self.body) if self.cfg.hypotheses.depth_search > 0 else []

    @cached_property
    def split(self) -> int:
        """The stages before the depth search or the limb flips (all when neither runs)."""
        hc, n = self.cfg.hypotheses, len(self.cfg.stages)
        flips = self.chains or (hc.limb_flips and limb_flip_pairs(self.body))
        return hc.flip_after if flips and 0 < hc.flip_after < n else n


@dataclasses.dataclass(frozen=True)
class Hypotheses:
    """``P`` people x ``H`` hypotheses (units of the problem, person-major) between two steps.

    Attributes:
        problem: their problems; ``problem.init`` holds every hypothesis' current parameters.
        people: ``P``.
        energy: ``(P, H)`` their energies at those parameters (``None`` until a fit scores them).
        camera_pending: the camera stage has yet to run (the next fit starts with it).
        retrieved: retrieved corpus starts joined them (every start then goes through the stages).
        last: the stage the last fit ended with; iterations: ``(P * H,)`` its iterations.
        before_flips: ``(energy (P, H1), facing (P, H1, 3))`` of the hypotheses a limb search
            replaced by flipped variants.
    """

    problem: FitProblem
    people: int
    energy: torch.Tensor | None = None
    camera_pending: bool = False
    retrieved: bool = False
    last: StageConfig | None = None
    iterations: torch.Tensor | None = None
    before_flips: tuple | None = None

    @property
    def per_person(self) -> int:
        return self.problem.batch // self.problem.group_size // self.people

    @property
    def params(self) -> Mapping[str, torch.Tensor]:
        return self.problem.init

    def winners(self) -> torch.Tensor:
        """``(P,)`` rows of each person's lowest-energy hypothesis."""
        return torch.arange(self.people) * self.per_person + torch.argmin(ranked(self.energy), 1)

    def take(self, rows: torch.Tensor, params: Mapping[str, torch.Tensor], **changes) -> Hypotheses:
        """Hypotheses ``rows`` of the problem (``P * H'`` of them, person-major) from ``params``."""
        return dataclasses.replace(self, problem=self.problem.take(rows, params), **changes)


@dataclasses.dataclass
class Selection:
    """People fitted under every hypothesis, and the winners.

    Attributes:
        params: winners' ``pose, shape, global_orient, transl`` ``(P, ...)``.
        best: ``(P,)`` index of the winning hypothesis.
        hyp_energy: ``(P, H)`` final energy of every hypothesis that went through the last stage
            (``HypothesesConfig.stage_keep``: by default only the best ones).
        hyp_params: those hypotheses' parameters ``(P * H, ...)``, person-major.
        hyp_facing: ``(P, H1, 3)`` facing direction (model ``+z``, camera frame) of every
            orientation hypothesis, before the limb flips (those left by ``stage_keep``).
        yaw_energy: ``(P, H1)`` their energies at that point (comparable within a person).
        problem: the :class:`FitProblem` of the final stages (``P * H`` problems).
        timings: stage -> seconds.
    """

    params: dict
    best: torch.Tensor
    hyp_energy: torch.Tensor
    hyp_params: dict
    hyp_facing: torch.Tensor
    yaw_energy: torch.Tensor
    problem: FitProblem
    timings: dict


def starts(s: Search) -> Hypotheses:
    """Every person under every yaw of ``HypothesesConfig.yaws_deg``, from the mean pose."""
    prob = prepare_problem(s.body, s.people, s.cameras, s.cfg, s.layout, s.cfg.hypotheses.yaws_deg)
    return Hypotheses(prob, len(s.people), camera_pending=s.cfg.camera.enabled)


def retrieval(s: Search, h: Hypotheses) -> Hypotheses:
    """``HypothesesConfig.retrieved`` more starts per person: the corpus poses whose projection best
    matches its 2D (:mod:`smplify.fitting.retrieval`), each at its own yaw and in-plane roll."""
    R, P = s.cfg.hypotheses.retrieved, h.people
    t0 = time.perf_counter()
    bank = corpus_bank(s.body, s.layout) if R > 0 else None
    if bank is None:
        return h
    base = prepare_problem(s.body, s.people, s.cameras, s.cfg, s.layout, (0.0,) * R)
    pose_r, go_r, roll_r = [], [], []
    for i in range(P):
        found = retrieve_starts(bank, base.data["target"][i * R], base.data["conf"][i * R], R)
        found = ((found or [(mean_pose(s.body), 0.0, 0.0)]) * R)[:R]
        pose_r += [f[0] for f in found]
        go_r += [float(f[1]) for f in found]
        roll_r += [float(f[2]) for f in found]
    init = dict(base.init)
    init["pose"] = torch.stack(pose_r)
    init["global_orient"] = oriented_rotvec(torch.tensor(go_r), torch.tensor(roll_r))
    with torch.no_grad():
        out = s.body(init["pose"], init["shape"], init["global_orient"], torch.zeros(P * R, 3), layout=s.layout)
    d = base.data
    init["transl"] = initial_translation(out.keypoints, d["conf"], d["target"], d["K"], d["depth0"])
    prob = interleave(h.problem, h.per_person, base.with_init(init), R, P)
    s.timings["retrieval"] = time.perf_counter() - t0
    return dataclasses.replace(h, problem=prob, retrieved=True)


def camera(s: Search, h: Hypotheses) -> Hypotheses:
    """The camera stage on every hypothesis; each person's ``keep_yaws`` best go on, each from
    ``pose_inits`` starting poses (off with retrieved starts, which all go on)."""
    hc, P, H = s.cfg.hypotheses, h.people, h.per_person
    keep, M = (H if hc.keep_yaws <= 0 else min(hc.keep_yaws, H)), hc.pose_inits
    if not h.camera_pending or h.retrieved or (keep >= H and M == 1):
        return h
    cam = fit_batch(s.body, h.problem, s.cfg, s.priors, stages=())
    s.timings.update(cam.timings)
    top = torch.topk(-ranked(cam.unit_energy.view(P, H)), keep, dim=1).indices    # (P, keep)
    rows = (torch.arange(P)[:, None] * H + top).reshape(-1).repeat_interleave(M)  # (P * keep * M,)
    init = {"pose": pose_inits(s.body, M).repeat(P * keep, 1, 1)}
    init |= {k: cam.params[k][rows] for k in ("shape", "global_orient", "transl")}
    return h.take(rows, init, camera_pending=False)


def fit_stages(s: Search, h: Hypotheses, stages: Sequence[StageConfig], keeps: Sequence[int] = ()) -> Hypotheses:
    """``h`` fitted through ``stages`` (after the camera stage if it is pending). Before stage
    ``i``, when ``0 < keeps[i] < H`` and every problem is a unit of its own, only each person's
    ``keeps[i]`` hypotheses of lowest energy at that stage's weights (scored at their current
    parameters, without refitting) go on."""
    if not stages:
        return h
    keeps = tuple(keeps) + (0,) * (len(stages) - len(keeps))
    prune = h.problem.group_size == 1
    prob, H, i, bf, pending = h.problem, h.per_person, 0, None, h.camera_pending
    while i < len(stages):
        j = i + 1
        while j < len(stages) and not (prune and 0 < keeps[j] < H):
            j += 1
        bf = fit_batch(s.body, prob, s.cfg if pending else s.no_cam, s.priors, stages=stages[i:j])
        s.timings.update(bf.timings)
        pending, prob = False, prob.with_init(bf.params)
        if j < len(stages):
            t0 = time.perf_counter()
            E = stage_energy(s.body, prob, s.no_cam, s.priors, stages[j]).view(h.people, H)
            rows = lowest_per_person(E, keeps[j])
            prob, H = prob.take(rows, {k: v[rows] for k, v in prob.init.items()}), keeps[j]
            s.timings[f"prune_{stages[j].name}"] = time.perf_counter() - t0
        i = j
    return dataclasses.replace(h, problem=prob, energy=bf.unit_energy.view(h.people, -1), camera_pending=False,
                               last=stages[-1], iterations=bf.iterations.get(stages[-1].name))


def early_stages(s: Search, h: Hypotheses) -> Hypotheses:
    """The stages before a limb search (all of them when none runs)."""
    return fit_stages(s, h, s.cfg.stages[:s.split], s.cfg.hypotheses.stage_keep[:s.split])


def late_stages(s: Search, h: Hypotheses) -> Hypotheses:
    """The stages after a limb search (none when none runs)."""
    return fit_stages(s, h, s.cfg.stages[s.split:], s.cfg.hypotheses.stage_keep[s.split:])


def _flipped(s: Search, h: Hypotheses, prob: FitProblem, what: str, t0: float) -> Hypotheses:
    s.timings[what] = time.perf_counter() - t0
    facing = facing_direction(h.params["global_orient"]).view(h.people, h.per_person, 3)
    return Hypotheses(prob, h.people, before_flips=(h.energy, facing))


def depth_search(s: Search, h: Hypotheses) -> Hypotheses:
    """``HypothesesConfig.depth_search``: every limb flip combination of each person's
    ``depth_search_hyps`` best hypotheses scored at the next stage's weights without refitting;
    the ``depth_search`` lowest distinct ones become the hypotheses."""
    hc, P, H = s.cfg.hypotheses, h.people, h.per_person
    if s.split >= len(s.cfg.stages) or not s.chains:
        return h
    t0 = time.perf_counter()
    Hs = H if hc.depth_search_hyps <= 0 else min(hc.depth_search_hyps, H)
    src = (torch.arange(P)[:, None] * H + torch.topk(-ranked(h.energy), Hs, dim=1).indices).reshape(-1)
    var = flip_combinations(s.body, {k: v[src] for k, v in h.params.items()}, s.chains)
    C = var["pose"].shape[0] // (P * Hs)
    cand = h.problem.take(src.repeat_interleave(C), var)
    Ec, joints = stage_energy(s.body, cand, s.no_cam, s.priors, s.cfg.stages[s.split], return_joints=True)
    Ec, joints = ranked(Ec).view(P, Hs * C), joints.view(P, Hs * C, -1, 3)
    n = min(hc.depth_search, Hs * C)
    pick = torch.cat([i * (Hs * C) + _distinct_lowest(Ec[i], joints[i], n) for i in range(P)])
    return _flipped(s, h, cand.take(pick, {k: v[pick] for k, v in var.items()}), "depth_search", t0)


def limb_flips(s: Search, h: Hypotheses) -> Hypotheses:
    """``HypothesesConfig.limb_flips`` (without the depth search): each person's best hypothesis
    once as it is and once per mirrored limb bone."""
    pairs = limb_flip_pairs(s.body) if s.cfg.hypotheses.limb_flips and not s.chains else []
    if s.split >= len(s.cfg.stages) or not pairs:
        return h
    t0 = time.perf_counter()
    sel = h.winners()
    var = flip_variants(s.body, {k: v[sel] for k, v in h.params.items()}, pairs)
    return _flipped(s, h, h.problem.take(sel.repeat_interleave(1 + len(pairs)), var), "flips", t0)


def final_flips(s: Search, h: Hypotheses) -> Hypotheses:
    """``HypothesesConfig.final_flips``: each winner's limb flip combinations scored at the last
    stage's weights without refitting; the winner and its ``final_flips`` lowest distinct ones
    refitted by the last stage (``final_flip_iters``), the winner's own continuation first."""
    hc, P = s.cfg.hypotheses, h.people
    chains = limb_chains(s.body) if hc.final_flips > 0 and h.problem.group_size == 1 else []
    if not chains:
        return h
    last = s.cfg.stages[-1]
    if hc.final_flip_iters > 0:
        last = dataclasses.replace(last, max_iters=hc.final_flip_iters)
    t0 = time.perf_counter()
    sel = h.winners()
    var = flip_combinations(s.body, {k: v[sel] for k, v in h.params.items()}, chains)
    C = var["pose"].shape[0] // P
    cand = h.problem.take(sel.repeat_interleave(C), var)
    Ec, joints = stage_energy(s.body, cand, s.no_cam, s.priors, last, return_joints=True)
    Ec = ranked(Ec).view(P, C)
    Ec[:, 0] = float("inf")  # the winner itself goes on anyway
    joints = joints.view(P, C, -1, 3)
    first = torch.zeros(1, dtype=torch.long)
    pick = torch.cat([torch.cat([first, _distinct_lowest(Ec[i], joints[i], hc.final_flips)]) + i * C
                      for i in range(P)])
    sub = cand.take(pick, {k: v[pick] for k, v in var.items()})
    t1 = time.perf_counter()
    s.timings["final_flips_scoring"] = t1 - t0
    out = fit_batch(s.body, sub, s.no_cam, s.priors, stages=(last,))
    s.timings["final_flips"] = time.perf_counter() - t1  # the refit (the timings do not overlap)
    return dataclasses.replace(h, problem=sub.with_init(out.params), energy=out.unit_energy.view(P, -1), last=last,
                               iterations=out.iterations.get(last.name))


def polish(s: Search, h: Hypotheses) -> Hypotheses:
    """Winners whose last stage stopped at its iteration cap continue it for up to
    ``OptimizerConfig.polish_iters`` more iterations, so that every returned fit has converged
    (the hypotheses were compared at the cap; a winner still moving along a valley, such as
    depth against size, can lower its energy by a fifth more)."""
    n = s.cfg.optimizer.polish_iters
    if n <= 0 or h.iterations is None or h.problem.group_size != 1:
        return h
    sel = h.winners()
    pick = sel[torch.nonzero(h.iterations[sel] >= h.last.max_iters).ravel()]
    if len(pick) == 0:
        return h
    t0 = time.perf_counter()
    sub = h.problem.take(pick, {k: v[pick] for k, v in h.params.items()})
    pf = fit_batch(s.body, sub, s.no_cam, s.priors, stages=(dataclasses.replace(h.last, max_iters=n),))
    s.timings["polish"] = time.perf_counter() - t0
    params = {k: v.clone() for k, v in h.params.items()}
    for k in params:
        params[k][pick] = pf.params[k]
    energy = h.energy.clone()
    energy.view(-1)[pick] = pf.unit_energy
    return dataclasses.replace(h, problem=h.problem.with_init(params), energy=energy, iterations=None)


def silhouette_stage(s: Search, h: Hypotheses) -> Hypotheses:
    """The search step that fits each person's winner through ``s.cfg.silhouette_stages`` (a
    no-op without them, or when nobody has silhouette rows). The winners' energies of the search
    are kept, so the ranking of the hypotheses is the search's own."""
    stages = s.cfg.silhouette_stages
    on = h.problem.data.get("sil_on")
    if not stages or on is None or not bool((on > 0).any()) or h.problem.group_size != 1:
        return h
    t0 = time.perf_counter()
    sel = h.winners()
    sub = h.problem.take(sel, {k: v[sel] for k, v in h.params.items()})
    if any(st.weights.get("joint_anchor", 0.0) > 0 for st in stages):
        with torch.no_grad():
            joints = s.body(*(sub.init[k] for k in ("pose", "shape", "global_orient", "transl"))).joints
        sub = sub.with_data(anchor_joints=joints)
    sub = best_build(s.body, sub, lambda c: stage_energy(s.body, c, s.no_cam, s.priors, stages[0]))
    out = fit_batch(s.body, sub, s.no_cam, s.priors, stages=stages)
    s.timings["silhouette_stage"] = time.perf_counter() - t0
    params = {k: v.clone() for k, v in h.params.items()}
    for k in params:
        params[k][sel] = out.params[k]
    return dataclasses.replace(h, problem=h.problem.with_init(params))


def selection(s: Search, h: Hypotheses) -> Selection:
    """The search's result: each person's winner, and what the hypotheses ended at."""
    P, H = h.people, h.per_person
    best = torch.argmin(ranked(h.energy), 1)
    sel = torch.arange(P) * H + best
    facing = facing_direction(h.params["global_orient"]).view(P, H, 3)
    yaw_energy, yaw_facing = h.before_flips if h.before_flips is not None else (h.energy, facing)
    return Selection({k: v[sel] for k, v in h.params.items()}, best, h.energy, dict(h.params), yaw_facing,
                     yaw_energy, h.problem, s.timings)


def lowest_per_person(energy: torch.Tensor, k: int) -> torch.Tensor:
    """Rows (person-major, ``(P * k,)``) of each person's ``k`` lowest energies ``(P, H)``, in
    their original order; non-finite energies rank last."""
    P, H = energy.shape
    top = torch.topk(-ranked(energy), k, dim=1).indices.sort(1).values
    return (torch.arange(P)[:, None] * H + top).reshape(-1)


def _distinct_lowest(energy: torch.Tensor, joints: torch.Tensor, n: int, min_dist: float = 0.05) -> torch.Tensor:
    """Indices of the ``n`` lowest energies ``(N,)`` whose joints ``(N, J, 3)`` (metres) differ from
    every one picked before by more than ``min_dist`` at some joint (padded with the next lowest
    when fewer are that distinct)."""
    order = torch.argsort(energy)
    order = order[torch.isfinite(energy[order])]
    picked: list[int] = []
    for i in order.tolist():
        if len(picked) == n:
            break
        if not picked or bool(((joints[picked] - joints[i]).norm(dim=-1).amax(-1) > min_dist).all()):
            picked.append(i)
    for i in torch.argsort(energy).tolist():
        if len(picked) == n:
            break
        if i not in picked:
            picked.append(i)
    return torch.tensor(picked, dtype=torch.long)
