"""SMPLify-X mode: the hands and the face join the late stages of an image fit.

**When** (:func:`plan`): the body model has fingers and a face over a body model without them
(``--model anny-hands-face``: :func:`smplify.body.registry.base_spec` gives ``anny``), or
``FitConfig.hands_face_model`` is ``"on"`` (then ``anny`` is fitted on ``anny-hands-face``:
:func:`smplify.body.registry.hands_face_spec`). The default ``anny`` is fitted body-only (its
fits are those of a body-only fitter), and so is an SMPL-X file (its hands in the body's late
stages); ``"off"`` fits the given body alone. The hands and face stages run for the people of an
image when one of them has :data:`MIN_POINTS` usable hand or face points
(:func:`has_points`, ``FitConfig.hands`` / ``face``); without them the fingers and the face stay
at rest and cost nothing.

**How** (:func:`fit_selected_hands_face`): the body's search runs as in a body-only fit
(:data:`smplify.fitting.fitter.IMAGE_STEPS`: every hypothesis, the annealing stages, the limb
flips), on the given body and its body points only (:func:`body_layout`), at the cost of a
body-only fit. Each person's best hypothesis (``FitConfig.hands_face_keep`` of them) then moves
to the hands-face body (:func:`switch`): ``cmu_mb``'s 31 bones are that body's first 31, with the
same names, order and shape parameters, so the parameters carry over as they are, with the
finger, jaw and eye bones at rest and the face units neutral. The stages of
``FitConfig.hands_face_stages`` fit them there, all people in one batch: the hands and the face
alone first (the body held), then everything together, the hand and face points with their own
weights and robust scales (:mod:`smplify.fitting.terms.reprojection`) and priors
(:mod:`smplify.fitting.terms.hand_prior`, :mod:`smplify.fitting.terms.face_prior`), as
SMPLify-X's last stages do.
After each of those stages, the face units the face prior leaves free, the head's rows and the
shape are solved by Gauss-Newton on the face points, the rest of the body held
(:mod:`smplify.fitting.face_solve`, ``FitConfig.face_solve_iters``): the stages' L-BFGS stops far
from that least squares, and the next stage starts from it.

Why after the search and not in its late stages: with the hands and face fitted in stages 3
and 4 and the final limb flips on every hypothesis, the body came out worse than a body-only fit
(synthetic people, ``bench_fit_hands_face.py``: PA-MPJPE 38.1 against 34.3 mm, also when the
hypotheses were ranked by the body's energy alone); after the body's search, 33.6 mm. A flipped
arm carries its fingers' fit with it, so the flips' hypotheses compete on hands that no longer
fit; and the 12 hypotheses of stage 3 would pay for the larger model.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np
import torch

from smplify.errors import ConfigError
from smplify.fitting import search
from smplify.fitting.core import stage_energy
from smplify.fitting.face_solve import solve_face
from smplify.fitting.init import part_classes
from smplify.fitting.model_cache import per_model
from smplify.fitting.objective import PriorSet, build_priors
from smplify.fitting.problem import FitProblem, choose_fit_layout, prepare_problem, rest_keypoints
from smplify.fitting.search import Hypotheses, Search, Selection
from smplify.keypoints import Keypoints2D, convert_layout, get_layout, layout_mapping

__all__ = ["MODES", "MIN_POINTS", "HandsFacePlan", "plan", "has_points", "body_layout", "carry_params",
           "switch", "body_view", "fit_selected_hands_face"]

#: ``FitConfig.hands_face_model`` values.
MODES = ("auto", "on", "off")

#: An image is fitted in SMPLify-X mode when one of its people has this many usable hand or face
#: points (fewer say nothing about a finger or an expression).
MIN_POINTS = 4


@dataclasses.dataclass(frozen=True)
class HandsFacePlan:
    """How the people of one input layout are fitted in SMPLify-X mode.

    Attributes:
        search_body: the body the search before runs on (``anny`` for ``anny-hands-face``).
        body: the hands-face body the late stages fit.
        spec: its model spec, for the result.
        layout: its fit layout (hands and face points included).
        body_layout: ``search_body``'s layout of the search (body points only).
        classes: the keypoint classes that are fitted (1 hands, 2 face).
    """

    search_body: object
    body: object
    spec: str
    layout: str
    body_layout: str
    classes: tuple[int, ...]


def _fitted_classes(layout: str, cfg) -> tuple[int, ...]:
    present = set(part_classes(get_layout(layout).joints).tolist())
    return tuple(c for c, on in ((1, cfg.hands), (2, cfg.face is not False)) if on and c in present)


def body_layout(body, layout: str) -> str:
    """The layout of ``body`` sharing the most *body* joints (no hand or face points) with
    ``layout``; of equals, the one with fewest joints (the cheapest to regress)."""
    src = get_layout(layout).name
    best, key = None, None
    for cand in body.layouts:
        names = get_layout(cand).joints
        ia, ib, ok = layout_mapping(src, cand)
        shared = ok & (ia == ib) & (part_classes(names) == 0)  # copies, not midpoints
        k = (int(shared.sum()), -len(names))
        if key is None or k > key:
            best, key = cand, k
    return best


def plan(body, layout: str, cfg, model_spec: str | None = None) -> HandsFacePlan | None:
    """The SMPLify-X plan for people of ``layout`` fitted by ``body`` under ``cfg``, or ``None``
    when they are fitted body-only (see the module doc; ``model_spec``: the body's spec,
    default ``body.name``). Cached per body, layout and settings."""
    from smplify.body.registry import base_spec

    mode = cfg.hands_face_model
    if mode not in MODES:
        raise ConfigError(f"hands_face_model={mode!r}: use one of {', '.join(MODES)}")
    spec = model_spec or body.name
    if mode == "off" or (mode == "auto" and base_spec(spec) == spec):
        return None
    classes = _fitted_classes(layout, cfg)
    key = ("hands_face_plan", get_layout(layout).name, classes, spec, mode)
    cache = per_model(body)
    if key not in cache:
        cache[key] = _make_plan(body, layout, classes, spec)
    return cache[key]


def _make_plan(body, layout: str, classes: tuple[int, ...], spec: str) -> HandsFacePlan | None:
    from smplify.body.registry import base_spec, hands_face_spec, load_body_model

    base = base_spec(spec)
    if base != spec:  # the given body has the fingers and face: search on its base body
        search_body, hf, hf_spec = load_body_model(base), body, spec
    else:
        hf_spec = hands_face_spec(spec)
        if hf_spec == spec:  # an SMPL-X file: nothing to switch to
            return None
        search_body, hf = body, load_body_model(hf_spec)
    fl = choose_fit_layout(hf, layout)
    valid, _ = rest_keypoints(hf, fl)
    cls = part_classes(get_layout(fl).joints)
    shared = layout_mapping(get_layout(layout).name, fl)[2] & valid.numpy()
    classes = tuple(c for c in classes if bool((shared & (cls == c)).any()))
    return HandsFacePlan(search_body, hf, hf_spec, fl, body_layout(search_body, layout), classes)


def has_points(p: HandsFacePlan, people: Sequence[Keypoints2D], cfg) -> bool:
    """Whether one of ``people`` has :data:`MIN_POINTS` usable points of the plan's fitted classes
    (the hands and face stages run only then)."""
    if not p.classes:
        return False
    cls = part_classes(get_layout(p.layout).joints)
    valid = rest_keypoints(p.body, p.layout)[0].numpy()
    want = np.isin(cls, p.classes) & valid
    for kp in people:
        _, conf = convert_layout(kp.xy, kp.conf, kp.layout, p.layout)
        if int(((conf >= cfg.data.min_conf) & want).sum()) >= MIN_POINTS:
            return True
    return False


def carry_params(body, hf, params: dict) -> dict:
    """``params`` of ``body`` (``(B, ...)`` each) as parameters of ``hf``: the pose padded with the
    bones ``hf`` adds (at rest), ``face_units`` neutral where ``hf`` has them.

    Raises:
        ConfigError: ``hf``'s joints do not start with ``body``'s.
    """
    out = dict(params)
    if hf is not body:
        J = len(body.joint_names)
        if tuple(hf.joint_names[:J]) != tuple(body.joint_names) or len(hf.shape_names) != len(body.shape_names):
            raise ConfigError(f"the {hf.name} model does not extend the {body.name} model's joints and shape; "
                              "its parameters cannot carry over")
        pose = params["pose"]
        out["pose"] = torch.cat([pose, pose.new_zeros(pose.shape[0], hf.num_pose_joints - pose.shape[1], 3)], 1)
    names = getattr(hf, "face_unit_names", None)
    if names and "face_units" not in out:
        out["face_units"] = params["pose"].new_zeros(params["pose"].shape[0], len(names))
    return out


def switch(s: Search, h: Hypotheses, p: HandsFacePlan, priors: PriorSet | None = None) -> tuple[Search, Hypotheses]:
    """Every hypothesis of ``h`` (``s``'s body) moved to the plan's body and layout: the search of
    the late stages and its hypotheses.

    The data rows of the new layout (those :func:`prepare_problem` makes with another shape:
    targets, weights, classes) come from the hands-face problem; the person's rows (intrinsics,
    2D size, depth, gravity weight...) stay those of the body fit, so a weight means the same
    before and after.
    """
    cfg = s.cfg.replace(face=True) if s.cfg.face is None else s.cfg  # FitConfig.face: on in these stages
    s2 = Search(p.body, cfg, priors, s.people, s.cameras, p.layout)
    s2.timings = s.timings
    s2.images = getattr(s, "images", [0] * len(s.people))
    P, H = h.people, h.per_person
    M = h.problem.group_size
    new = prepare_problem(p.body, s.people, s.cameras, cfg, p.layout, (0.0,))
    person = torch.arange(P).repeat_interleave(H * M)
    old = h.problem.data
    data = dict(old)
    for k, v in new.data.items():
        if k not in old or old[k].shape[1:] != v.shape[1:]:
            data[k] = v[person]
    dc = cfg.data
    cls = torch.as_tensor(part_classes(get_layout(p.layout).joints))
    data["joint_class"] = cls[None].expand(len(person), -1)
    data["part_sigma"] = torch.tensor([dc.sigma, dc.hand_sigma, dc.face_sigma])[cls][None].expand(len(person), -1)
    init = carry_params(s.body, p.body, dict(h.params))
    prob = FitProblem(p.layout, data, init, M, h.problem.share_shape)
    return s2, dataclasses.replace(h, problem=prob)  # energy: the body search's until a stage runs


def _curl_fingers(p: HandsFacePlan, h: Hypotheses, cfg) -> Hypotheses:
    """``h`` with the fingers of each hand that has :data:`MIN_POINTS` usable points curled by
    ``cfg.finger_start_deg`` (:meth:`smplify.priors.hand_prior.HandPrior.curled`); a hand without
    them keeps the pose the body's search gave it (nothing would move it)."""
    from smplify.fitting.terms.hand_prior import has_fingers

    if not cfg.finger_start_deg or 1 not in p.classes or not has_fingers(p.body):
        return h
    cache = per_model(p.body)
    key = ("finger_sides", p.layout)
    if key not in cache:
        from smplify.priors.hand_prior import HandPrior

        prior = HandPrior(p.body)
        joints = get_layout(p.layout).joints
        cls = part_classes(joints)
        sides = [(prior.rows[torch.tensor([n in bones for n in prior.joint_names])],
                  torch.tensor([c == 1 and n.startswith(side) for c, n in zip(cls, joints)]))
                 for side, bones in p.body.hand_joint_names.items()]
        cache[key] = prior, sides
    prior, sides = cache[key]
    pose = h.params["pose"]
    curled = prior.curled(pose, cfg.finger_start_deg)
    out = pose.clone()
    conf = h.problem.data["conf"]
    for rows, kp in sides:
        who = torch.nonzero((conf[:, kp] > 0).sum(1) >= MIN_POINTS).flatten()
        out[who[:, None], rows[None]] = curled[who[:, None], rows[None]]
    return dataclasses.replace(h, problem=h.problem.with_init({**h.params, "pose": out}))


def _solve_face(s: Search, h: Hypotheses, p: HandsFacePlan, shape: bool) -> Hypotheses:
    """``h`` with its face units, head rows and (``shape``) shape solved on the face points
    (:func:`smplify.fitting.face_solve.solve_face`, ``FitConfig.face_solve_iters`` steps), the
    units the face prior holds left as they are."""
    cfg = s.cfg
    if cfg.face_solve_iters <= 0 or 2 not in p.classes or "face_units" not in h.params:
        return h
    t0 = time.perf_counter()
    from smplify.priors.face_prior import SHOWN_UNITS

    free = torch.tensor([n in SHOWN_UNITS for n in p.body.face_unit_names])
    params = solve_face(p.body, h.problem, cfg, free, cfg.face_solve_iters,
                        shape_ridge=100.0 if shape else None,
                        identity_ridge=None if shape else cfg.face_identity_ridge,
                        identity_min_px=cfg.face_identity_min_px)
    s.timings["face_solve"] = s.timings.get("face_solve", 0.0) + time.perf_counter() - t0
    return dataclasses.replace(h, problem=h.problem.with_init(params))


def body_view(stage):
    """``stage`` as the body sees it: its weights without the hand and face points and priors
    (what the hypotheses that went on are ranked by)."""
    return dataclasses.replace(stage.with_weights(hand_prior=0.0, face_prior=0.0), hands=0.0, face=0.0)


def fit_selected_hands_face(body, p: HandsFacePlan, people: Sequence[Keypoints2D], cameras, cfg,
                            priors: PriorSet | None = None, images: Sequence[int] | None = None, *,
                            steps: Sequence = (), masks: Sequence | None = None) -> Selection:
    """:func:`smplify.fitting.fitter.fit_selected` in SMPLify-X mode (see the module doc): ``P``
    people, each with its camera, in one batch; the selection holds the plan's body's
    parameters (``face_units`` included where it has them); ``images``: as for ``fit_selected``;
    ``steps``: the body's search (:data:`smplify.fitting.fitter.IMAGE_STEPS`); ``masks``: as for
    ``fit_selected``."""
    s = Search(p.search_body, cfg, priors if p.search_body is body else None, people, cameras, p.body_layout,
               masks)
    s.images = list(images) if images is not None else [0] * len(people)
    h = search.starts(s)
    for step in steps:
        h = step(s, h)
    rows = search.lowest_per_person(h.energy, min(cfg.hands_face_keep, h.per_person))
    # the kept hypotheses' energies with them: without a hand or face point no stage rescores
    # them, and the selection pairs each energy with its hypothesis
    h = h.take(rows, {k: v[rows] for k, v in h.params.items()}, energy=h.energy.reshape(-1)[rows].view(h.people, -1),
               before_flips=None)
    s2, h = switch(s, h, p, build_priors(p.body, cfg.priors))
    if not has_points(p, people, cfg):  # nothing to fit them to: fingers at rest, face neutral
        return search.selection(s2, h)
    # the face solved after each stage: the next starts from it. The shape is freed only in the
    # solves a stage follows, so that the body's stage fits the body to it (freed in the last
    # too, 2-3 m: body PA-MPJPE 34.1 against 33.2 mm; docs/tuning.md, hands and face)
    # the fingers start curled: flat, they sit where bending towards the palm and away from it
    # project alike, and a flexed finger was fitted bent backwards (docs/tuning.md)
    stages = cfg.hands_face_stages
    if stages:
        h = _curl_fingers(p, h, cfg)
    for i, stage in enumerate(stages):
        h = _solve_face(s2, search.fit_stages(s2, h, (stage,)), p, cfg.face_solve_shape and i < len(stages) - 1)
    if not stages:
        h = _solve_face(s2, h, p, False)
    if h.per_person > 1:
        E = stage_energy(s2.body, h.problem, s2.no_cam, s2.priors, body_view(s2.cfg.hands_face_stages[-1]))
        h = dataclasses.replace(h, energy=E.view(h.people, -1))
    return search.selection(s2, h)
