"""The floor step: one ground plane per image, estimated from its fitted people, then each
person's last stage refitted with the floor term (:mod:`smplify.fitting.terms.floor`).

Off by default; on when the last stage weights ``floor`` (:func:`with_floor`). After the search
has chosen each person's winner:

- the world's up in the camera frame: the mean torso direction (mid-hips to mid-shoulders) of the
  image's upright people (those the gravity prior is fully on for: :func:`gravity_weight
  <smplify.fitting.problem.gravity_weight>` 1), the camera's own ``-y`` (a level camera, the
  gravity prior's mode) when nobody stands;
- the floor's height along it: the median of the people's contact heights (their lowest points,
  :func:`~smplify.fitting.terms.floor.contact_height`), so that one person jumping among several
  standing does not lift it;
- every person's last stage again with the floor term, from the winner. A person alone gets a
  floor through their own lowest point: only the points near it are pulled level (both feet on
  the ground). Between people the shared floor fixes their relative depth, which 2D alone leaves
  to the size prior.
"""

from __future__ import annotations

import dataclasses
import time

import torch

from smplify.fitting.config import FitConfig
from smplify.fitting.core import fit_batch
from smplify.fitting.terms.floor import contact_height
from smplify.keypoints import get_layout

__all__ = ["floor", "with_floor", "floor_rows"]

_NOT_CONTACT = ("eye", "ear", "nose", "mouth", "head", "neck")


def with_floor(cfg: FitConfig, weight: float = 1.0) -> FitConfig:
    """``cfg`` with the floor term weighted ``weight`` in the last stage (the floor step's refit)."""
    stages = cfg.stages[:-1] + (cfg.stages[-1].with_weights(floor=weight),)
    return cfg.replace(stages=stages)


def _up_vectors(kp: torch.Tensor, upright: torch.Tensor, images: list[int], layout: str) -> torch.Tensor:
    """``(P, 3)`` the world's up per person: their image's upright people's mean torso direction."""
    names = get_layout(layout).joints
    level = torch.tensor([0.0, -1.0, 0.0])
    need = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
    if not all(n in names for n in need):
        return level.expand(len(images), 3).clone()
    ls, rs, lh, rh = (names.index(n) for n in need)
    torso = torch.nn.functional.normalize(0.5 * (kp[:, ls] + kp[:, rs]) - 0.5 * (kp[:, lh] + kp[:, rh]), dim=-1)
    out = []
    for m in images:
        rows = [i for i, mm in enumerate(images) if mm == m and bool(upright[i])]
        out.append(torch.nn.functional.normalize(torso[rows].mean(0), dim=0) if rows else level)
    return torch.stack(out)


def floor_rows(keypoints: torch.Tensor, data, images: list[int], layout: str) -> dict[str, torch.Tensor]:
    """The floor term's rows for ``P`` fitted people: ``keypoints (P, K, 3)`` (camera metres),
    ``data`` their problems' rows (``conf``, ``joint_class``, ``gravity_weight``), ``images``
    the image index of each (one floor per image)."""
    names = get_layout(layout).joints
    contact = torch.tensor([not any(w in n for w in _NOT_CONTACT) for n in names])
    mask = (data["conf"] > 0) & (data["joint_class"] == 0) & contact
    up = _up_vectors(keypoints, data["gravity_weight"] >= 0.99, images, layout)
    low = contact_height(keypoints, up, mask)
    height = torch.empty_like(low)
    for m in set(images):
        rows = [i for i, mm in enumerate(images) if mm == m]
        height[rows] = low[rows].median()
    return {"floor_up": up, "floor_height": height, "floor_weight": torch.ones_like(low), "floor_mask": mask}


def floor(s, h):
    """The search step (see the module docstring); ``h`` unchanged when the last stage does not
    weight ``floor`` or the problems are grouped (video windows)."""
    last = s.cfg.stages[-1]
    if last.weights.get("floor", 0.0) <= 0 or h.problem.group_size != 1:
        return h
    t0 = time.perf_counter()
    sel = h.winners()
    params = {k: v[sel] for k, v in h.params.items()}
    prob = h.problem.take(sel, params)
    with torch.no_grad():
        kp = s.body(**params, layout=s.layout).keypoints
    images = list(getattr(s, "images", None) or [0] * h.people)
    sub = prob.with_data(**floor_rows(kp, prob.data, images, s.layout))
    it = s.cfg.hypotheses.final_flip_iters
    stage = dataclasses.replace(last, max_iters=it) if it > 0 else last
    out = fit_batch(s.body, sub, s.no_cam, s.priors, stages=(stage,))
    s.timings["floor"] = time.perf_counter() - t0
    return dataclasses.replace(h, problem=sub.with_init(out.params), energy=out.unit_energy.view(h.people, 1),
                               last=stage, iterations=out.iterations.get(stage.name))
