"""Fit the people of one image: keypoints -> problems -> :func:`fit_batch` -> :class:`FitResult`.

Every person is fitted under every orientation hypothesis (``config.hypotheses.yaws_deg``) in
one batch; the hypothesis with the lowest final energy wins. Keypoints are matched by joint
name: when the body regresses the input layout it is used directly, else the input is
converted (by name) to the body layout that shares the most joints with it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np
import roma
import torch

from smplify.camera import Camera
from smplify.fitting.config import FitConfig
from smplify.fitting.core import fit_batch, stage_energy
from smplify.fitting.flips import flip_combinations, flip_variants, limb_chains, limb_flip_pairs
from smplify.fitting.retrieval import corpus_bank, mean_pose, pose_inits, retrieve_starts
from smplify.fitting.init import initial_translation, oriented_rotvec
from smplify.fitting.objective import build_priors
from smplify.fitting.problem import (FitProblem, choose_fit_layout, gravity_weight, interleave, prepare_problem,
                                     rest_keypoints)
from smplify.fitting.quality import NOT_ENOUGH_KEYPOINTS, assess_fit
from smplify.fitting.result import FitQuality, FitResult, PersonFit
from smplify.keypoints import Keypoints2D, convert_layout, get_layout

__all__ = ["fit_people", "fit_images", "fit_selected", "Selection", "choose_fit_layout", "prepare_problem", "facing_direction",
           "gravity_weight"]


def facing_direction(global_orient: torch.Tensor) -> torch.Tensor:
    """``(B, 3)`` unit facing direction (the model's ``+z``) in camera coordinates."""
    return roma.rotvec_to_rotmat(global_orient)[..., :, 2]


@dataclasses.dataclass
class Selection:
    """People fitted under every hypothesis, and the winners.

    Attributes:
        params: winners' ``pose, shape, global_orient, transl`` ``(P, ...)``.
        best: ``(P,)`` index of the winning hypothesis.
        hyp_energy: ``(P, H)`` final energy of every hypothesis that went through the last stage
            (``HypothesesConfig.stage_keep``: by default only the best one).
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


def fit_selected(body, people: Sequence[Keypoints2D], cameras: Sequence[Camera], cfg: FitConfig,
                 fit_layout: str | None = None, *, priors=None) -> Selection:
    """Fit ``P`` people (each with its own camera) under every orientation hypothesis in one
    batch and keep each person's lowest-energy hypothesis. People must have enough keypoints."""
    fl = fit_layout or choose_fit_layout(body, people[0].layout)
    priors = priors if priors is not None else build_priors(body, cfg.priors)
    yaws = cfg.hypotheses.yaws_deg
    H = len(yaws)
    P = len(people)
    prob = prepare_problem(body, people, cameras, cfg, fl, yaws)
    hc = cfg.hypotheses
    keep = H if hc.keep_yaws <= 0 else min(hc.keep_yaws, H)
    M = hc.pose_inits
    timings = {}
    run_cfg = cfg
    no_cam = cfg.replace(camera=dataclasses.replace(cfg.camera, enabled=False))
    t_ret = time.perf_counter()
    bank = corpus_bank(body, fl) if hc.retrieved > 0 else None
    if bank is not None:
        # mean pose at every yaw + the corpus poses that project most like each person
        R = hc.retrieved
        base = prepare_problem(body, people, cameras, cfg, fl, (0.0,) * R)
        pose_r, go_r, roll_r = [], [], []
        for i in range(P):
            c = base.data["conf"][i * R]
            starts = retrieve_starts(bank, base.data["target"][i * R], c, R)
            starts = starts or [(mean_pose(body), 0.0, 0.0)]
            starts = (starts * R)[:R]
            pose_r += [s_[0] for s_ in starts]
            go_r += [float(s_[1]) for s_ in starts]
            roll_r += [float(s_[2]) for s_ in starts]
        init = dict(base.init)
        init["pose"] = torch.stack(pose_r)
        init["global_orient"] = oriented_rotvec(torch.tensor(go_r), torch.tensor(roll_r))
        with torch.no_grad():
            out = body(init["pose"], init["shape"], init["global_orient"], torch.zeros(P * R, 3), layout=fl)
        d = base.data
        init["transl"] = initial_translation(out.keypoints, d["conf"], d["target"], d["K"], d["depth0"])
        base = dataclasses.replace(base, init=init)
        prob = interleave(prob, H, base, R, P)
        H = H + R
        keep, M = H, 1
        timings["retrieval"] = time.perf_counter() - t_ret
    if cfg.camera.enabled and (keep < H or M > 1):
        # camera stage on every yaw, then only the best yaws go on, each from M poses
        cam = fit_batch(body, prob, cfg, priors, stages=())
        timings.update(cam.timings)
        Ec = cam.unit_energy.view(P, H)
        top = torch.topk(-Ec, keep, dim=1).indices                      # (P, keep)
        rows = (torch.arange(P)[:, None] * H + top).reshape(-1)          # (P*keep,)
        rows = rows.repeat_interleave(M)                                 # (P*keep*M,)
        inits = pose_inits(body, M).repeat(P * keep, 1, 1)
        init = {"pose": inits, "shape": cam.params["shape"][rows],
                "global_orient": cam.params["global_orient"][rows], "transl": cam.params["transl"][rows]}
        prob = prob.take(rows, init)
        H = keep * M
        run_cfg = no_cam
    stages = tuple(cfg.stages)
    chains = limb_chains(body) if hc.depth_search > 0 else []
    pairs = limb_flip_pairs(body) if (hc.limb_flips and not chains) else []
    if (chains or pairs) and 0 < hc.flip_after < len(stages):
        # the first stages on every hypothesis, then limb depth variants of the best ones
        bf1, prob, H = _fit_pruned(body, prob, run_cfg, priors, stages[:hc.flip_after],
                                   hc.stage_keep[:hc.flip_after], P, H, timings)
        E1 = bf1.unit_energy.view(P, H)
        E1f = torch.where(torch.isfinite(E1), E1, torch.full_like(E1, float("inf")))
        yaw_facing = facing_direction(bf1.params["global_orient"]).view(P, H, 3)
        t0 = time.perf_counter()
        if chains:
            # every flip combination of each person's best hypotheses, scored without refitting
            Hs = H if hc.depth_search_hyps <= 0 else min(hc.depth_search_hyps, H)
            src = (torch.arange(P)[:, None] * H + torch.topk(-E1f, Hs, dim=1).indices).reshape(-1)
            var = flip_combinations(body, {k: v[src] for k, v in bf1.params.items()}, chains)
            C = var["pose"].shape[0] // (P * Hs)
            cand = prob.take(src.repeat_interleave(C), var)
            Ec, joints = stage_energy(body, cand, no_cam, priors, stages[hc.flip_after],
                                      return_joints=True)
            Ec = torch.where(torch.isfinite(Ec), Ec, torch.full_like(Ec, float("inf"))).view(P, Hs * C)
            joints = joints.view(P, Hs * C, -1, 3)
            H = min(hc.depth_search, Hs * C)
            pick = torch.cat([i * (Hs * C) + _distinct_lowest(Ec[i], joints[i], H) for i in range(P)])
            prob = cand.take(pick, {k: v[pick] for k, v in var.items()})
            timings["depth_search"] = time.perf_counter() - t0
        else:
            # the best hypothesis once per mirrored limb bone
            sel1 = torch.arange(P) * H + torch.argmin(E1f, 1)
            var = flip_variants(body, {k: v[sel1] for k, v in bf1.params.items()}, pairs)
            H = 1 + len(pairs)
            prob = prob.take(sel1.repeat_interleave(H), var)
            timings["flips"] = time.perf_counter() - t0
        bf, prob, H = _fit_pruned(body, prob, no_cam, priors, stages[hc.flip_after:],
                                  hc.stage_keep[hc.flip_after:], P, H, timings)
    else:
        bf, prob, H = _fit_pruned(body, prob, run_cfg, priors, stages, hc.stage_keep, P, H,
                                  timings)
        E1, yaw_facing = None, None
    E = bf.unit_energy.view(P, H)
    best = torch.argmin(torch.where(torch.isfinite(E), E, torch.full_like(E, float("inf"))), 1)
    sel = torch.arange(P) * H + best
    last = stages[-1]
    if hc.final_flips > 0 and prob.group_size == 1 and limb_chains(body):
        if hc.final_flip_iters > 0:
            last = dataclasses.replace(last, max_iters=hc.final_flip_iters)
        bf, prob, H = _final_flips(body, prob, bf, sel, last, no_cam, priors,
                                   hc.final_flips, P, timings)
        E = bf.unit_energy.view(P, H)
        best = torch.argmin(torch.where(torch.isfinite(E), E, torch.full_like(E, float("inf"))), 1)
        sel = torch.arange(P) * H + best
    params = {k: v[sel] for k, v in bf.params.items()}
    polished = _polish(body, prob, bf, sel, last, cfg, priors, timings)
    if polished is not None:
        rows, pf = polished
        hyp = {k: v.clone() for k, v in bf.params.items()}
        for k in hyp:
            hyp[k][sel[rows]] = pf.params[k]
        E = E.clone()
        E.view(-1)[sel[rows]] = pf.unit_energy
        bf = dataclasses.replace(bf, params=hyp)
        params = {k: v[sel] for k, v in hyp.items()}
    facing = facing_direction(bf.params["global_orient"]).view(P, H, 3)
    if E1 is None:
        E1, yaw_facing = E, facing
    return Selection(params, best, E, bf.params, yaw_facing, E1, prob, timings)


def _final_flips(body, prob: FitProblem, bf, sel: torch.Tensor, last, no_cam: FitConfig, priors,
                 k: int, P: int, timings: dict):
    """Each winner ``sel`` and its ``k`` lowest distinct limb flip combinations (scored at the
    last stage's weights without refitting) refitted by the last stage: ``(BatchFit, FitProblem,
    k + 1)``, the winner's own continuation first."""
    t0 = time.perf_counter()
    win = {key: v[sel] for key, v in bf.params.items()}
    var = flip_combinations(body, win, limb_chains(body))
    C = var["pose"].shape[0] // P
    cand = prob.take(sel.repeat_interleave(C), var)
    Ec, joints = stage_energy(body, cand, no_cam, priors, last, return_joints=True)
    Ec = torch.where(torch.isfinite(Ec), Ec, torch.full_like(Ec, float("inf"))).view(P, C)
    Ec[:, 0] = float("inf")  # the winner itself goes on anyway
    joints = joints.view(P, C, -1, 3)
    pick = torch.cat([torch.cat([torch.zeros(1, dtype=torch.long), _distinct_lowest(Ec[i], joints[i], k)]) + i * C
                      for i in range(P)])
    sub = cand.take(pick, {key: v[pick] for key, v in var.items()})
    t1 = time.perf_counter()
    timings["final_flips_scoring"] = t1 - t0
    out = fit_batch(body, sub, no_cam, priors, stages=(last,))
    timings["final_flips"] = time.perf_counter() - t1  # the refit (the timings do not overlap)
    return out, sub, k + 1


def _polish(body, prob: FitProblem, bf, sel: torch.Tensor, last, cfg: FitConfig, priors,
            timings: dict):
    """Continue the last stage on the winners ``sel`` that stopped at its iteration cap, up to
    ``cfg.optimizer.polish_iters`` more iterations, so that every returned fit has converged
    (the hypotheses were compared at the cap; a winner still moving along a valley, such as
    depth against size, can lower its energy by a fifth more).

    Returns:
        ``(rows, BatchFit)``: the positions in ``sel`` that were refitted and their fits, or
        ``None`` when every winner had converged (or polishing is off).
    """
    n = cfg.optimizer.polish_iters
    its = bf.iterations.get(last.name)
    if n <= 0 or its is None or prob.group_size != 1:
        return None
    rows = torch.nonzero(its[sel] >= last.max_iters).ravel()
    if len(rows) == 0:
        return None
    t0 = time.perf_counter()
    pick = sel[rows]
    sub = prob.take(pick, {k: v[pick] for k, v in bf.params.items()})
    no_cam = cfg.replace(camera=dataclasses.replace(cfg.camera, enabled=False))
    pf = fit_batch(body, sub, no_cam, priors,
                   stages=(dataclasses.replace(last, max_iters=n),))
    timings["polish"] = time.perf_counter() - t0
    return rows, pf


def _fit_pruned(body, prob: FitProblem, cfg: FitConfig, priors, stages, keeps, P: int, H: int,
                timings: dict):
    """Fit ``prob`` (``P * H`` problems, person-major) through ``stages``; before stage ``i``, when
    ``0 < keeps[i] < H``, only each person's ``keeps[i]`` hypotheses of lowest energy at that
    stage's weights (scored once at the current parameters, without refitting) go on.

    Returns:
        ``(BatchFit of the last fitted problems, their FitProblem, hypotheses per person)``.
    """
    keeps = tuple(keeps) + (0,) * (len(stages) - len(keeps))
    no_cam = cfg.replace(camera=dataclasses.replace(cfg.camera, enabled=False))
    prune = prob.group_size == 1
    run_cfg, i, bf = cfg, 0, None
    while i < len(stages):
        j = i + 1
        while j < len(stages) and not (prune and 0 < keeps[j] < H):
            j += 1
        bf = fit_batch(body, prob, run_cfg, priors, stages=stages[i:j])
        timings.update(bf.timings)
        run_cfg = no_cam
        if j < len(stages):
            t0 = time.perf_counter()
            mid = prob.take(torch.arange(prob.batch), bf.params)
            E = stage_energy(body, mid, no_cam, priors, stages[j]).view(P, H)
            rows = lowest_per_person(E, keeps[j])
            prob = mid.take(rows, {k: v[rows] for k, v in bf.params.items()})
            H = keeps[j]
            timings[f"prune_{stages[j].name}"] = time.perf_counter() - t0
        i = j
    return bf, prob, H


def lowest_per_person(energy: torch.Tensor, k: int) -> torch.Tensor:
    """Rows (person-major, ``(P * k,)``) of each person's ``k`` lowest energies ``(P, H)``, in
    their original order; NaN counts as infinite."""
    P, H = energy.shape
    e = torch.where(torch.isnan(energy), torch.full_like(energy, float("inf")), energy)
    top = torch.topk(-e, k, dim=1).indices.sort(1).values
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


def _not_enough(kp: Keypoints2D, n: int, need: int) -> PersonFit:
    q = FitQuality(float("nan"), float("nan"), float("nan"), n, (),
                   (f"{NOT_ENOUGH_KEYPOINTS}: {n} usable, need at least {need}",))
    return PersonFit(False, kp, q, track_id=kp.track_id)


def fit_people(body, people: Sequence[Keypoints2D], camera: Camera, config: FitConfig | None = None, *,
               model_spec: str | None = None, image_path: str | None = None,
               diagnostics: dict | None = None) -> FitResult:
    """Fit every person of one image (see the module docstring).

    Args:
        body: a :class:`~smplify.body.base.BodyModel`.
        people: the detected / annotated people (any layouts; each is matched by joint name).
        camera: the image's intrinsics.
        config: :class:`FitConfig` (default settings when ``None``).
        model_spec: the body spec recorded in the result (default ``body.name``).
        image_path: recorded in the result.
        diagnostics: if a dict, it receives per input person (index -> dict) the ``hyp_energy``
            ``(H,)``, ``hyp_facing`` ``(H, 3)`` and ``best`` hypothesis (numpy), for benchmarks.
    Returns:
        :class:`FitResult` with one :class:`PersonFit` per input person, in input order.
    """
    return fit_images(body, [(people, camera, image_path)], config, model_spec=model_spec,
                      diagnostics=[diagnostics])[0]


def fit_images(body, items: Sequence[tuple[Sequence[Keypoints2D], Camera, str | None]],
               config: FitConfig | None = None, *, model_spec: str | None = None,
               diagnostics: Sequence[dict | None] | None = None) -> list[FitResult]:
    """Fit the people of several images as one batch (each person with its image's camera).

    Every problem has its own line search and stopping test, so the fits equal
    :func:`fit_people` image by image to rounding, at a fraction of the time per image (the cost
    of an evaluation is its number of tensor operations, nearly independent of the batch size).

    Args:
        items: ``(people, camera, image_path)`` per image.
        config, model_spec: as for :func:`fit_people`.
        diagnostics: per image, a dict or ``None`` (see :func:`fit_people`).
    Returns:
        one :class:`FitResult` per item, in order; ``timings`` of the batch are shared by all.
    """
    cfg = config or FitConfig()
    t_start = time.perf_counter()
    old_threads = torch.get_num_threads()
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    try:
        return _fit(body, [(list(p), c, ip) for p, c, ip in items], cfg, model_spec or body.name,
                    t_start, list(diagnostics) if diagnostics is not None else [None] * len(items))
    finally:
        if cfg.threads > 0:
            torch.set_num_threads(old_threads)


def _fit(body, items, cfg, model_spec, t_start, diagnostics) -> list[FitResult]:
    priors = build_priors(body, cfg.priors)
    results: list[list[PersonFit | None]] = [[None] * len(people) for people, _, _ in items]
    groups: dict[tuple[str, str], list[tuple[int, int]]] = {}
    for m, (people, _, _) in enumerate(items):
        in_layout = people[0].layout if people else "coco17"
        for i, kp in enumerate(people):
            fl = choose_fit_layout(body, kp.layout)
            valid, _ = rest_keypoints(body, fl)
            _, conf = convert_layout(kp.xy, kp.conf, kp.layout, fl)
            n = int(((conf >= cfg.data.min_conf) & valid.numpy()).sum())
            if n < cfg.data.min_keypoints:
                results[m][i] = _not_enough(kp, n, cfg.data.min_keypoints)
            else:
                groups.setdefault((fl, in_layout), []).append((m, i))
    timings: dict = {}
    for (fl, in_layout), idxs in groups.items():
        people = [items[m][0][i] for m, i in idxs]
        cams = [items[m][1] for m, _ in idxs]
        sel_fit = fit_selected(body, people, cams, cfg, fl, priors=priors)
        for k, v in sel_fit.timings.items():
            timings[k] = timings.get(k, 0.0) + v
        t0 = time.perf_counter()
        fits = _person_fits(body, sel_fit, people, cams, fl, in_layout)
        for j, (m, i) in enumerate(idxs):
            results[m][i] = fits[j]
            if diagnostics[m] is not None:
                diagnostics[m][i] = {"hyp_energy": sel_fit.hyp_energy[j].numpy(),
                                     "hyp_facing": sel_fit.hyp_facing[j].numpy(), "best": int(sel_fit.best[j])}
        timings["outputs"] = timings.get("outputs", 0.0) + time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    return [FitResult(cam, model_spec, tuple(body.joint_names), tuple(body.shape_names),
                      people[0].layout if people else "coco17", tuple(res), image_path, None, dict(timings))
            for (people, cam, image_path), res in zip(items, results)]


def _person_fits(body, sel_fit: Selection, people, cams, fl: str, in_layout: str) -> list[PersonFit]:
    """One :class:`PersonFit` per fitted person of ``sel_fit`` (outputs, quality flags)."""
    from smplify.camera import project_points

    prob, E, best, params = sel_fit.problem, sel_fit.hyp_energy, sel_fit.best, sel_fit.params
    facing, Ey = sel_fit.hyp_facing, sel_fit.yaw_energy
    H = E.shape[1]
    sel = torch.arange(len(people)) * H + best
    with torch.no_grad():
        out_fit = body(**params, layout=fl)
        xyz_in, valid_in = _keypoints_in_layout(body, params, out_fit, fl, in_layout)
        xyz_c, _ = _keypoints_in_layout(body, params, out_fit, fl, "coco17")
    d = prob.data
    K = d["K"][sel]
    fit2d_fl = project_points(out_fit.keypoints, K).numpy()
    fit2d_in = project_points(torch.as_tensor(xyz_in), K).numpy()
    fits = []
    for j, (kp, camera) in enumerate(zip(people, cams)):
        if not all(torch.isfinite(v[j]).all() for v in params.values()):
            fits.append(PersonFit(False, kp, FitQuality(float("nan"), float("nan"), float("nan"), 0, (),
                                                        ("fit diverged (non-finite parameters)",)),
                                  track_id=kp.track_id))
            continue
        extra = []
        # a runner-up hypothesis facing the other way with nearly the same energy
        e = Ey[j]
        order = torch.argsort(e)
        if len(e) > 1:
            b0, r = order[0], order[1]
            cosang = float((facing[j, b0] * facing[j, r]).sum())
            if cosang < 0 and float(e[r] - e[b0]) < 0.05 * max(float(e[b0]), 1.0):
                extra.append("facing direction ambiguous")
        conf_used = d["conf"][j * H].numpy() > 0
        q = assess_fit(float(E[j, best[j]]), fit2d_fl[j], d["target"][j * H].numpy(), conf_used,
                       get_layout(fl).joints, float(d["scale"][j * H]), (camera.width, camera.height),
                       float(params["transl"][j, 2]), extra)
        fits.append(PersonFit(
            True, kp, q, pose=params["pose"][j].numpy(), shape=params["shape"][j].numpy(),
            global_orient=params["global_orient"][j].numpy(), transl=params["transl"][j].numpy(),
            keypoints3d=xyz_in[j], keypoints3d_valid=valid_in, keypoints3d_coco17=xyz_c[j],
            keypoints2d_fit=fit2d_in[j], track_id=kp.track_id))
    return fits


def _keypoints_in_layout(body, params, out_fit, fit_layout: str, layout: str):
    """``(B, K, 3)`` numpy keypoints of ``layout`` and ``(K,)`` validity, from the body directly
    when it regresses ``layout``, else converted from the fit layout by joint name."""
    name = get_layout(layout).name
    if name == fit_layout:
        v = out_fit.keypoint_valid
        return out_fit.keypoints.numpy(), (np.ones(out_fit.keypoints.shape[1], bool) if v is None else v.numpy().astype(bool))
    if name in body.layouts:
        out = body(**params, layout=name)
        v = out.keypoint_valid
        return out.keypoints.numpy(), (np.ones(out.keypoints.shape[1], bool) if v is None else v.numpy().astype(bool))
    v = out_fit.keypoint_valid
    vf = (np.ones(out_fit.keypoints.shape[1]) if v is None else v.numpy()).astype(np.float32)
    xyz, c = convert_layout(out_fit.keypoints.numpy(), np.broadcast_to(vf, out_fit.keypoints.shape[:2]),
                            fit_layout, name)
    return xyz, (c[0] > 0) if len(c) else np.zeros(len(get_layout(name)), bool)
