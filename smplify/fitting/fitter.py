"""Fit the people of images: keypoints -> problems -> the search -> :class:`FitResult`.

Every person is fitted under every hypothesis (orientations, corpus starts, limb flips: the
steps of :mod:`smplify.fitting.search`) in one batch; the hypothesis with the lowest final
energy wins. A body model with fingers and a face over a body model (``anny-hands-face``) is
fitted in SMPLify-X mode (:mod:`smplify.fitting.hands_face`: the search on the body model, then
the hands and face stages). Keypoints are matched by joint name: when the body regresses the input layout it
is used directly, else the input is converted (by name) to the body layout that shares the most
joints with it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np
import torch

from smplify.camera import Camera
from smplify.fitting import hands_face, search
from smplify.fitting.config import FitConfig
from smplify.fitting.floor import floor as floor_step
from smplify.fitting.objective import PriorSet, build_priors
from smplify.fitting.problem import choose_fit_layout, prepare_problem, rest_keypoints
from smplify.fitting.quality import NOT_ENOUGH_KEYPOINTS, assess_fit, usable_keypoints
from smplify.fitting.result import FitQuality, FitResult, PersonFit
from smplify.fitting.search import Search, Selection, facing_direction
from smplify.fitting.silhouette_rows import image_targets, silhouette_on, silhouettes
from smplify.fitting.terms.height import depth_sd
from smplify.keypoints import Keypoints2D, convert_layout, get_layout

__all__ = ["fit_people", "fit_images", "fit_selected", "Selection", "choose_fit_layout", "prepare_problem",
           "facing_direction", "IMAGE_STEPS"]

#: The search of an image fit, after :func:`~smplify.fitting.search.starts` (see
#: :mod:`smplify.fitting.search`).
IMAGE_STEPS = (search.retrieval, search.camera, silhouettes, search.early_stages, search.depth_search,
               search.limb_flips, search.late_stages, search.final_flips, floor_step, search.polish,
               search.silhouette_stage)


def fit_selected(body, people: Sequence[Keypoints2D], cameras: Sequence[Camera], cfg: FitConfig,
                 fit_layout: str | None = None, *, priors: PriorSet | None = None,
                 images: Sequence[int] | None = None, masks: Sequence | None = None) -> Selection:
    """Fit ``P`` people (each with its own camera) under every hypothesis in one batch
    (:data:`IMAGE_STEPS`) and keep each person's lowest-energy one. People must have enough
    keypoints; ``priors``: the terms built for ``body`` (built from ``cfg.priors`` if ``None``);
    ``images``: each person's image index (people of one image share a floor; default: all one);
    ``masks``: per person a :class:`~smplify.fitting.silhouette_rows.SilhouetteTarget` or ``None``
    (default: each person's own ``mask``, without occluders)."""
    s = Search(body, cfg, priors, people, cameras, fit_layout or choose_fit_layout(body, people[0].layout), masks)
    s.images = list(images) if images is not None else [0] * len(people)
    h = search.starts(s)
    for step in IMAGE_STEPS:
        h = step(s, h)
    return search.selection(s, h)


def _not_enough(kp: Keypoints2D, n: int, need: int, why: str = "") -> PersonFit:
    q = FitQuality(float("nan"), float("nan"), float("nan"), n, (),
                   (f"{NOT_ENOUGH_KEYPOINTS}: {n} usable, need at least {need}" + (f"; {why}" if why else ""),))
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
        return _fit(body, [(list(p), c, ip) for p, c, ip in items], cfg, model_spec or body.name, t_start,
                    list(diagnostics) if diagnostics is not None else [None] * len(items))
    finally:
        if cfg.threads > 0:
            torch.set_num_threads(old_threads)


def _image_plan(body, people, cfg, model_spec: str):
    """The image's SMPLify-X plan (:mod:`smplify.fitting.hands_face`), or ``None`` (body only)."""
    if not people or len({kp.layout for kp in people}) > 1:
        return None
    return hands_face.plan(body, people[0].layout, cfg, model_spec)


def _fit(body, items, cfg, model_spec, t_start, diagnostics) -> list[FitResult]:
    priors = build_priors(body, cfg.priors)
    results: list[list[PersonFit | None]] = [[None] * len(people) for people, _, _ in items]
    groups: dict[tuple, list[tuple[int, int]]] = {}
    plans = [_image_plan(body, people, cfg, model_spec) for people, _, _ in items]
    targets = [image_targets(people, (cam.height, cam.width)) if silhouette_on(cfg) else
               ([None] * len(people), [None] * len(people)) for people, cam, _ in items]
    for m, (people, cam, _) in enumerate(items):
        in_layout = people[0].layout if people else "coco17"
        for i, kp in enumerate(people):
            fl = plans[m].body_layout if plans[m] else choose_fit_layout(body, kp.layout)
            valid, _ = rest_keypoints(plans[m].search_body if plans[m] else body, fl)
            xy, conf = convert_layout(kp.xy, kp.conf, kp.layout, fl)
            n, why = usable_keypoints(np.asarray(xy), (np.asarray(conf) >= cfg.data.min_conf) & valid.numpy(),
                                      (cam.width, cam.height))
            if n < cfg.data.min_keypoints:
                results[m][i] = _not_enough(kp, n, cfg.data.min_keypoints, why)
            else:
                groups.setdefault((fl, in_layout, plans[m]), []).append((m, i))
    timings: dict = {}
    for (fl, in_layout, plan), idxs in groups.items():
        people = [items[m][0][i] for m, i in idxs]
        cams = [items[m][1] for m, _ in idxs]
        if plan is None:
            sel_fit = fit_selected(body, people, cams, cfg, fl, priors=priors, images=[m for m, _ in idxs],
                                   masks=[targets[m][0][i] for m, i in idxs])
        else:
            sel_fit = hands_face.fit_selected_hands_face(body, plan, people, cams, cfg, priors,
                                                         images=[m for m, _ in idxs], steps=IMAGE_STEPS,
                                                         masks=[targets[m][0][i] for m, i in idxs])
        for k, v in sel_fit.timings.items():
            timings[k] = timings.get(k, 0.0) + v
        t0 = time.perf_counter()
        fits = (_person_fits(body, sel_fit, people, cams, fl, in_layout) if plan is None else
                _person_fits(plan.body, sel_fit, people, cams, plan.layout, in_layout))
        for j, (m, i) in enumerate(idxs):
            results[m][i] = fits[j]
            if diagnostics[m] is not None:
                diagnostics[m][i] = {"hyp_energy": sel_fit.hyp_energy[j].numpy(),
                                     "hyp_facing": sel_fit.hyp_facing[j].numpy(), "best": int(sel_fit.best[j])}
        timings["outputs"] = timings.get("outputs", 0.0) + time.perf_counter() - t0
    for m, (_, notes) in enumerate(targets):
        results[m] = [_mask_note(r, why) for r, why in zip(results[m], notes)]
    timings["total"] = time.perf_counter() - t_start
    out = []
    for (people, cam, image_path), res, plan in zip(items, results, plans):
        b, spec = (plan.body, plan.spec) if plan else (body, model_spec)
        out.append(FitResult(cam, spec, tuple(b.joint_names), tuple(b.shape_names),
                             people[0].layout if people else "coco17", tuple(res), image_path, None, dict(timings),
                             face_unit_names=tuple(getattr(b, "face_unit_names", ()))))
    return out


def _mask_note(fit: PersonFit | None, why: str | None) -> PersonFit | None:
    """``fit`` with a warning that its mask was not used, and why (``why`` ``None``: as it is)."""
    if why is None or fit is None:
        return fit
    q = dataclasses.replace(fit.quality, warnings=(*fit.quality.warnings, f"silhouette term off: {why}"))
    return dataclasses.replace(fit, quality=q)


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
    dsd = depth_sd(body, params["shape"], d["height_m"][sel] if "height_m" in d else None, params["transl"][:, 2])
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
        q = dataclasses.replace(q, depth_sd_m=float(dsd[j]))
        fits.append(PersonFit(
            True, kp, q, pose=params["pose"][j].numpy(), shape=params["shape"][j].numpy(),
            global_orient=params["global_orient"][j].numpy(), transl=params["transl"][j].numpy(),
            keypoints3d=xyz_in[j], keypoints3d_valid=valid_in, keypoints3d_coco17=xyz_c[j],
            keypoints2d_fit=fit2d_in[j], track_id=kp.track_id,
            face_units=params["face_units"][j].numpy() if "face_units" in params else None))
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
