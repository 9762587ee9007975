"""Person masks turned into the silhouette term's data rows, and the search step that adds them.

Each person with a usable mask (:func:`mask_problem`: the image's size, not empty) becomes a
:class:`SilhouetteTarget`: their own mask, and where the other people of the image are (the
occluders: a body part hidden behind someone in front is not outside the silhouette). A
target gives the rows of :class:`smplify.fitting.terms.silhouette.Silhouette` (``(P, ...)``,
repeated for every hypothesis of the person):

- ``sil_dt (P, G, G)``: on a square grid over the person (their mask's and keypoints' box, a
  margin around it), the signed distance in pixels to the edge of where the body may project
  (negative inside):
  their own mask (above :data:`ALLOWED_PROB`), the occluders, or where the mask does not look
  (outside its box: outside the image, or the crop a detector segmented), or along the bones of
  their confident keypoints (:data:`BONE_WIDTH`);
- ``sil_box (P, 3)``: the grid's ``x0, y0`` and side in pixels (continuous coordinates, pixel
  ``i`` spanning ``[i, i + 1)``);
- ``sil_pts (P, N, 2)``: up to ``N`` pixels of their own mask on a regular stride (the pixels the
  body must cover), ``sil_ptw (P, N)`` 1 for those and 0 for padding;
- ``sil_on (P,)``: 1 for a person with a target, 0 without (their rows are zeros).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np
import torch

from smplify.keypoints import Keypoints2D, PersonMask, get_layout

__all__ = ["SilhouetteTarget", "mask_problem", "image_targets", "target_rows", "silhouette_rows",
           "silhouettes", "silhouette_on", "with_silhouette", "without_silhouette", "GRID", "MASK_SAMPLES",
           "SURFACE_SAMPLES", "COVER_SURFACE_SAMPLES", "MIN_MASK_PIXELS", "SILHOUETTE_WEIGHT", "SILHOUETTE_OPTIMIZE",
           "SILHOUETTE_ITERS", "ANCHOR_WEIGHT", "BUILD_NAMES", "BUILD_VALUES", "build_candidates", "best_build"]

#: Cells per side of the distance grid (a 300 px person's grid cells are about 3.5 px).
GRID = 128
#: Mask pixels the body must cover, per person.
MASK_SAMPLES = 256
#: Surface points of the body projected per evaluation (:mod:`smplify.fitting.surface_points`).
SURFACE_SAMPLES = 512
#: Of those, the ones the mask pixels look for their nearest among (the first of the
#: farthest-point order, evenly spread themselves).
COVER_SURFACE_SAMPLES = 256
#: Pixels of a mask above this probability are where the body may be; those above 0.5 are the
#: ones it must cover (a detector's uncertain fringe neither pushes nor pulls).
ALLOWED_PROB = 0.25
#: The person's bones between keypoints of at least this confidence are where the body may be
#: too, this fraction of their 2D size wide (about a forearm): a mask that misses a limb the
#: keypoints show (a thin arm held out, a foot beyond the segmented crop) does not push it away.
BONE_CONF = 0.5
BONE_WIDTH = 0.06
#: The term's weight in the silhouette stage when it is asked for (:func:`with_silhouette`,
#: ``--silhouette``): docs/tuning.md, "Silhouette".
SILHOUETTE_WEIGHT = 300.0
#: The silhouette stage's joint anchor (:class:`~smplify.fitting.terms.joint_anchor.JointAnchor`):
#: the joints stay near the search's, so the mask moves the shape and the limbs' twist more than
#: their depth (docs/tuning.md, "Silhouette").
ANCHOR_WEIGHT = 1.0
#: The parameter blocks the silhouette stage moves, and its iterations at most.
SILHOUETTE_OPTIMIZE = ("pose", "shape", "global_orient", "transl")
SILHOUETTE_ITERS = 30
#: The shape parameters that make a body thicker at the same skeleton (anny's phenotypes), and the
#: values the silhouette stage tries for each before it refits (:func:`build_candidates`): the
#: term's gradient barely moves them (their blendshapes change the outline by a pixel or two,
#: less than the mask's own errors), while clothed people are wider than the default body at
#: every one of the annotated COCO people (docs/tuning.md, "Silhouette").
BUILD_NAMES = ("muscle", "weight")
BUILD_VALUES = (0.75, 1.0)
#: A mask with fewer pixels above 0.5 than this is treated as empty.
MIN_MASK_PIXELS = 50
_MARGIN = 0.15      # the grid's margin around the person, in units of their box's longer side
_WORK = 3 * GRID    # the distance transform's working resolution (pixels per side, at most)


@dataclasses.dataclass(frozen=True, eq=False)
class SilhouetteTarget:
    """One person's silhouette: ``mask`` and ``occluders`` ``(H, W)`` bool (the other people of the
    image, where this one may be hidden), or ``None``."""

    mask: PersonMask
    occluders: np.ndarray | None = None


def mask_problem(mask: PersonMask | None, image_size: tuple[int, int]) -> str | None:
    """Why ``mask`` cannot serve the silhouette term of an ``image_size`` ``(H, W)`` image, or ``None``."""
    if mask is None:
        return "no mask"
    if tuple(mask.image_size) != tuple(image_size):
        H, W = mask.image_size
        return (f"the mask is {W}x{H} px but the image is {image_size[1]}x{image_size[0]}; "
                "give a mask of the image's size")
    if mask.area() < MIN_MASK_PIXELS:
        return f"the mask is empty ({mask.area()} pixels above 0.5)"
    return None


def image_targets(people: Sequence[Keypoints2D], image_size: tuple[int, int]
                  ) -> tuple[list[SilhouetteTarget | None], list[str | None]]:
    """The targets of one image's people (``None`` for those without a usable mask), and per
    person why their mask is not used (``None`` when it is, or when they have none)."""
    problems = [mask_problem(p.mask, image_size) for p in people]
    usable = [p.mask if why is None else None for p, why in zip(people, problems)]
    binary = [None if m is None else m.binary() for m in usable]
    targets = []
    for i, m in enumerate(usable):
        if m is None:
            targets.append(None)
            continue
        others = [b for j, b in enumerate(binary) if j != i and b is not None]
        targets.append(SilhouetteTarget(m, np.any(others, axis=0) if others else None))
    notes = [None if (why is None or p.mask is None) else why for p, why in zip(people, problems)]
    return targets, notes


def _grid_box(mask: PersonMask, points: np.ndarray) -> tuple[int, int, int]:
    """``(x0, y0, side)`` integer pixels of the square grid over the mask's and the points' box."""
    x0, y0, x1, y1 = mask.box
    if len(points):
        x0, y0 = min(x0, points[:, 0].min()), min(y0, points[:, 1].min())
        x1, y1 = max(x1, points[:, 0].max()), max(y1, points[:, 1].max())
    side = max(x1 - x0, y1 - y0, 8.0) * (1 + 2 * _MARGIN)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return int(math.floor(cx - side / 2)), int(math.floor(cy - side / 2)), int(math.ceil(side))


def _allowed_crop(allowed: np.ndarray, box: tuple[int, int, int, int], x0: int, y0: int, side: int) -> np.ndarray:
    """``(side, side)`` bool crop of ``allowed`` ``(H, W)`` at ``(x0, y0)``, True outside the mask's
    ``box`` ``(x0, y0, x1, y1)``: outside the image, and outside the part of it the mask's source
    looked at (a detector's mask covers the person's crop only, a limb beyond it is unseen)."""
    out = np.ones((side, side), bool)
    xa, ya, xb, yb = max(x0, box[0]), max(y0, box[1]), min(x0 + side, box[2]), min(y0 + side, box[3])
    if xb > xa and yb > ya:
        out[ya - y0:yb - y0, xa - x0:xb - x0] = allowed[ya:yb, xa:xb]
    return out


def _mask_samples(mask: PersonMask, n: int) -> np.ndarray:
    """``(<= n, 2)`` pixel centres of the mask on a regular stride, evenly thinned to ``n``."""
    ys, xs = np.nonzero(mask.prob > 0.5)
    stride = max(1, int(math.sqrt(len(xs) / n)))
    keep = (xs % stride == stride // 2) & (ys % stride == stride // 2)
    pts = np.stack([xs[keep], ys[keep]], 1).astype(np.float32) + np.asarray(mask.offset, np.float32) + 0.5
    if len(pts) > n:
        pts = pts[np.linspace(0, len(pts) - 1, n).round().astype(int)]
    return pts


def _draw_bones(crop: np.ndarray, person: Keypoints2D, x0: int, y0: int) -> np.ndarray:
    """``crop`` (bool, its pixel ``(0, 0)`` at image pixel ``(x0, y0)``) with the person's bones
    between keypoints of confidence >= :data:`BONE_CONF` drawn in, :data:`BONE_WIDTH` of their
    2D size wide."""
    import cv2

    ok = person.conf >= BONE_CONF
    if ok.sum() < 2:
        return crop
    xy = person.xy - np.array([x0, y0])
    width = max(1, int(round(BONE_WIDTH * float(np.ptp(person.xy[ok], axis=0).max()))))
    canvas = crop.astype(np.uint8)
    for a, b in get_layout(person.layout).edge_indices():
        if ok[a] and ok[b]:
            cv2.line(canvas, tuple(int(round(v * 16)) for v in xy[a]), tuple(int(round(v * 16)) for v in xy[b]),
                     1, width, cv2.LINE_8, 4)
    return canvas.astype(bool)


def _signed_distance(region: np.ndarray) -> np.ndarray:
    """``(h, w)`` float32 pixels from each pixel centre to the edge of ``region`` (bool), negative
    inside: it interpolates linearly across the edge, so the grid's bilinear reading finds the edge
    to a fraction of a cell (an unsigned distance, 0 inside, would blur it outwards)."""
    import cv2

    u8 = region.astype(np.uint8)
    outside = cv2.distanceTransform(1 - u8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    inside = cv2.distanceTransform(u8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.where(region, 0.5 - inside, outside - 0.5).astype(np.float32)


def target_rows(target: SilhouetteTarget, person: Keypoints2D, min_conf: float = 0.05,
                mask_samples: int = MASK_SAMPLES) -> dict[str, np.ndarray]:
    """One person's rows (see the module docstring) from their target and keypoints (pixels), with
    ``mask_samples`` mask pixels to cover."""
    import cv2

    mask = target.mask
    allowed = mask.full() > ALLOWED_PROB
    if target.occluders is not None:
        allowed |= target.occluders
    x0, y0, side = _grid_box(mask, person.xy[person.conf >= min_conf])
    crop = _draw_bones(_allowed_crop(allowed, mask.box, x0, y0, side), person, x0, y0)
    f = min(1.0, _WORK / side)
    if f < 1.0:
        n = max(int(round(side * f)), GRID)
        crop = cv2.resize(crop.astype(np.float32), (n, n), interpolation=cv2.INTER_AREA) > 0.5
        f = n / side
    grid = cv2.resize(_signed_distance(crop) / f, (GRID, GRID), interpolation=cv2.INTER_AREA)
    pts = _mask_samples(mask, mask_samples)
    ptw = np.zeros(mask_samples, np.float32)
    ptw[:len(pts)] = 1.0
    pts = np.concatenate([pts, np.zeros((mask_samples - len(pts), 2), np.float32)])
    return {"sil_dt": grid, "sil_box": np.array([x0, y0, side], np.float32), "sil_pts": pts, "sil_ptw": ptw,
            "sil_on": np.float32(1.0)}


def silhouette_rows(targets: Sequence[SilhouetteTarget | None], people: Sequence[Keypoints2D],
                    min_conf: float = 0.05) -> dict[str, torch.Tensor] | None:
    """The ``(P, ...)`` rows of ``P`` people (zeros and ``sil_on`` 0 for those without a target), or
    ``None`` when nobody has one."""
    rows = [None if t is None else target_rows(t, p, min_conf) for t, p in zip(targets, people)]
    first = next((r for r in rows if r is not None), None)
    if first is None:
        return None
    zero = {k: np.zeros_like(v) for k, v in first.items()}
    return {k: torch.as_tensor(np.stack([(r if r is not None else zero)[k] for r in rows])) for k in first}


def silhouettes(s, h):
    """The search step that adds the silhouette rows of ``s.masks`` (one :class:`SilhouetteTarget`
    or ``None`` per person; by default each person's own mask without occluders) to every
    hypothesis, so that the silhouette term can weigh in (a no-op when nobody has a mask)."""
    if not silhouette_on(s.cfg):
        return h
    targets = getattr(s, "masks", None)
    if targets is None:
        targets = [None if p.mask is None or mask_problem(p.mask, (c.height, c.width)) else SilhouetteTarget(p.mask)
                   for p, c in zip(s.people, s.cameras)]
    t0 = time.perf_counter()
    rows = silhouette_rows(targets, s.people, s.cfg.data.min_conf)
    if rows is None:
        return h
    s.timings["silhouette_rows"] = time.perf_counter() - t0
    per = h.problem.batch // h.people
    return dataclasses.replace(h, problem=h.problem.with_data(**{k: v.repeat_interleave(per, 0) for k, v in rows.items()}))




def build_candidates(body, shape: torch.Tensor) -> torch.Tensor:
    """``(P * C, S)`` each of the ``P`` shapes ``shape (P, S)`` with every combination of its own
    value and :data:`BUILD_VALUES` for each of :data:`BUILD_NAMES` (``C`` of them, its own shape
    first); ``(P, S)`` unchanged for a body without those parameters."""
    idx = [body.shape_names.index(n) for n in BUILD_NAMES if n in body.shape_names]
    if not idx:
        return shape
    grid = torch.cartesian_prod(*[torch.tensor((float("nan"), *BUILD_VALUES), dtype=shape.dtype)] * len(idx))
    grid = grid.view(-1, len(idx))                                             # (C, k), nan: own value
    out = shape[:, None].repeat(1, len(grid), 1)                               # (P, C, S)
    own = out[:, :, idx]
    out[:, :, idx] = torch.where(torch.isnan(grid), own, grid.expand_as(own))
    return out.reshape(-1, shape.shape[1])


def best_build(body, prob, score):
    """``prob`` (a :class:`~smplify.fitting.problem.FitProblem` of one unit per person) started
    from the lowest-energy of its shape's :func:`build_candidates`, its other starting
    parameters unchanged; ``score(candidates) -> (U,)`` their energies (the silhouette stage's
    :func:`~smplify.fitting.core.stage_energy`, the term included: see
    :class:`~smplify.fitting.terms.silhouette.Silhouette`)."""
    P = prob.batch
    shapes = build_candidates(body, prob.init["shape"])
    C = shapes.shape[0] // P
    if C == 1:
        return prob
    rows = torch.arange(P).repeat_interleave(C)
    e = score(prob.take(rows, {**{k: v[rows] for k, v in prob.init.items()}, "shape": shapes}))
    e = torch.where(torch.isfinite(e), e, torch.full_like(e, float("inf"))).view(P, C)
    return prob.with_init({**prob.init, "shape": shapes[torch.arange(P) * C + e.argmin(1)]})


def silhouette_on(cfg) -> bool:
    """Whether any stage of ``cfg`` (its search's or its silhouette stages) weights the silhouette term."""
    return any(st.weights.get("silhouette", 0.0) > 0 for st in (*cfg.stages, *cfg.silhouette_stages))


def with_silhouette(cfg, weight: float | None = None, optimize: tuple[str, ...] | None = None):
    """``cfg`` (a :class:`~smplify.fitting.config.FitConfig`) with a silhouette stage after its
    search (:func:`smplify.fitting.search.silhouette_stage`): the last stage's weights, the joints
    anchored at :data:`ANCHOR_WEIGHT` and the silhouette term at ``weight`` (default
    :data:`SILHOUETTE_WEIGHT`), the parameter blocks ``optimize`` free (default
    :data:`SILHOUETTE_OPTIMIZE`), each person started from their best build
    (:func:`best_build`). People with a usable mask are then fitted to it too. Off by
    default (docs/tuning.md, "Silhouette")."""
    w = SILHOUETTE_WEIGHT if weight is None else float(weight)
    last = cfg.stages[-1]
    stage = dataclasses.replace(last, name="silhouette",
                                weights={**last.weights, "silhouette": w, "joint_anchor": ANCHOR_WEIGHT},
                                optimize=SILHOUETTE_OPTIMIZE if optimize is None else tuple(optimize),
                                max_iters=SILHOUETTE_ITERS)
    return cfg.replace(silhouette_stages=(stage,))


def without_silhouette(cfg):
    """``cfg`` with the silhouette term's weight 0 in every stage and no silhouette stage: masks
    are then only outputs."""
    return cfg.replace(stages=tuple(st.with_weights(silhouette=0.0) for st in cfg.stages), silhouette_stages=())
