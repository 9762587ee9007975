"""The problems a batched fit solves: :class:`FitProblem`, and making them from 2D keypoints.

A :class:`FitProblem` holds ``B`` problems: each one's starting parameters and its data rows
(``FitProblem.data``: every value ``(B, ...)``, gathered by the same row index whenever
problems are selected, repeated or merged), so that a new term brings new data without new
fields. :func:`prepare_problem` makes the problems of people seen in images (every person under
every orientation hypothesis).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np
import torch

from smplify.camera import Camera
from smplify.fitting.init import (TORSO_JOINTS, estimate_depth, initial_translation, keypoint_classes,
                                  oriented_rotvec, torso_roll)
from smplify.fitting.model_cache import per_model
from smplify.fitting.retrieval import mean_pose
from smplify.fitting.terms.bone_directions import cue_rows
from smplify.fitting.terms.height import height_rows, size_factor, start_shapes
from smplify.fitting.terms.reprojection import keypoint_weights
from smplify.keypoints import Keypoints2D, convert_layout, get_layout, layout_mapping

__all__ = ["FitProblem", "interleave", "prepare_problem", "gravity_weight", "choose_fit_layout",
           "rest_keypoints"]


@dataclasses.dataclass(frozen=True)
class FitProblem:
    """``B`` fitting problems.

    Attributes:
        layout: the body layout the model's keypoints are regressed in (``None``: none).
        data: per-problem rows ``(B, ...)`` the terms read. Made from 2D keypoints
            (:func:`prepare_problem`): ``target (B, K, 2)`` pixels, ``conf (B, K)`` data weights
            in [0, 1] (0 = missing or not regressed by the body), ``K (B, 3, 3)`` intrinsics,
            ``scale (B,)`` the person's 2D extent in pixels, ``depth0 (B,)`` the
            similar-triangles depth in metres, ``joint_class (B, K)`` (0 body / 1 hand / 2
            face), ``torso (B, K)`` bool and ``gravity_weight (B,)``; other terms add theirs.
        init: starting ``pose (B, J-1, 3)``, ``shape (B, S)``, ``global_orient (B, 3)``,
            ``transl (B, 3)``.
        group_size: problems per unit (``M``, one optimisation problem; ``B`` a multiple of it).
        share_shape: one shape per unit (the first member's ``init["shape"]`` starts it).
    """

    layout: str | None
    data: Mapping[str, torch.Tensor]
    init: Mapping[str, torch.Tensor]
    group_size: int = 1
    share_shape: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", MappingProxyType(dict(self.data)))
        object.__setattr__(self, "init", MappingProxyType(dict(self.init)))
        B = self.batch
        bad = [k for k, v in self.data.items() if v.shape[0] != B]
        if bad or B % self.group_size:
            raise ValueError(f"{B} problems in units of {self.group_size}; data rows {bad} do not have {B} rows")

    @property
    def batch(self) -> int:
        return int(self.init["transl"].shape[0])

    def take(self, rows: torch.Tensor, init: Mapping[str, torch.Tensor]) -> FitProblem:
        """The problems ``rows`` (repeats allowed) with new starting parameters."""
        return dataclasses.replace(self, data={k: v[rows] for k, v in self.data.items()}, init=init)

    def with_init(self, init: Mapping[str, torch.Tensor]) -> FitProblem:
        return dataclasses.replace(self, init=init)

    def with_data(self, **rows: torch.Tensor) -> FitProblem:
        """These problems with data rows added or replaced."""
        return dataclasses.replace(self, data={**self.data, **rows})

    def grouped(self, group_size: int, share_shape: bool = False) -> FitProblem:
        """The same problems in units of ``group_size``."""
        return dataclasses.replace(self, group_size=group_size, share_shape=share_shape)


def interleave(a: FitProblem, Ha: int, b: FitProblem, Hb: int, P: int) -> FitProblem:
    """Problems of ``a`` (``P * Ha``) and ``b`` (``P * Hb``) merged person-major (``P * (Ha + Hb)``);
    the data rows both have."""
    def cat(x, y):
        return torch.cat([x.view(P, Ha, *x.shape[1:]), y.view(P, Hb, *y.shape[1:])], 1).reshape(
            P * (Ha + Hb), *x.shape[1:])
    return dataclasses.replace(a, data={k: cat(v, b.data[k]) for k, v in a.data.items() if k in b.data},
                               init={k: cat(a.init[k], b.init[k]) for k in a.init})


def choose_fit_layout(body, layout: str) -> str:
    """The body layout to fit keypoints of ``layout`` in: itself if the body regresses it, else
    the body layout sharing the most joints (by name) with it."""
    name = get_layout(layout).name
    if name in body.layouts:
        return name
    best, best_n = None, -1
    for cand in body.layouts:
        n = int(layout_mapping(name, cand)[2].sum())
        if n > best_n:
            best, best_n = cand, n
    return best


def rest_keypoints(body, layout: str) -> tuple[torch.Tensor, np.ndarray]:
    """``(valid (K,) bool, keypoints (K, 3))`` of ``layout`` on the rest body (cached per model)."""
    cache = per_model(body)
    key = ("rest_keypoints", layout)
    if key not in cache:
        with torch.no_grad():
            out = body(**body.zero_params(1), layout=layout)
        valid = out.keypoint_valid if out.keypoint_valid is not None else torch.ones(out.keypoints.shape[1], dtype=torch.bool)
        cache[key] = (valid.bool().cpu(), out.keypoints[0].cpu().numpy())
    return cache[key]


def gravity_weight(roll: torch.Tensor, fade_deg: tuple[float, float]) -> torch.Tensor:
    """``(B,)`` the gravity prior's weight for people whose 2D body axis
    (:func:`~smplify.fitting.init.torso_roll`) is at ``roll`` radians from the image's up: 1 below
    ``fade_deg[0]`` degrees, 0 beyond ``fade_deg[1]``, linear between (an axis that cannot be
    measured counts as upright). No camera roll turns an upright body that far, so such a
    person lies (or hangs): the prior's upright segments would only bend the limbs."""
    a, b = fade_deg
    deg = torch.rad2deg(roll.abs())
    return ((b - deg) / max(b - a, 1e-6)).clamp(0.0, 1.0)


def prepare_problem(body, people: Sequence[Keypoints2D], cameras: Sequence[Camera], cfg,
                    fit_layout: str, yaws_deg: Sequence[float]) -> FitProblem:
    """One :class:`FitProblem` with ``len(people) * len(yaws_deg)`` problems, person-major: each
    person (with its camera) under each yaw hypothesis, from the mean pose (``cfg.init_pose``)."""
    valid, rest3d = rest_keypoints(body, fit_layout)
    names = get_layout(fit_layout).joints
    H = len(yaws_deg)
    tg, cf, Ks, sc, d0, rolls = [], [], [], [], [], []
    for kp, cam in zip(people, cameras):
        xy, conf = convert_layout(kp.xy, kp.conf, kp.layout, fit_layout)
        conf = keypoint_weights(conf, valid.numpy(), names, cfg.data)
        vis = conf > 0
        h = float(np.ptp(xy[vis, 1])) if vis.sum() >= 2 else 100.0
        w = float(np.ptp(xy[vis, 0])) if vis.sum() >= 2 else 100.0
        scale = max(h, w, 20.0)  # the person's extent: lying people are wide, not tall
        z0 = estimate_depth(xy, conf, rest3d, names, 0.5 * (cam.fx + cam.fy)) * size_factor(body, kp)
        roll = torso_roll(xy, conf, names)
        for _ in range(H):
            tg.append(xy), cf.append(conf), Ks.append(cam.K()), sc.append(scale), d0.append(z0)
            rolls.append(roll)
    B = len(tg)
    target = torch.as_tensor(np.stack(tg), dtype=torch.float32)
    conf = torch.as_tensor(np.stack(cf), dtype=torch.float32)
    K = torch.as_tensor(np.stack(Ks), dtype=torch.float32)
    depth0 = torch.as_tensor(d0, dtype=torch.float32)
    roll = torch.tensor(rolls, dtype=torch.float32)
    yaws = torch.tensor([math.radians(y) for y in yaws_deg], dtype=torch.float32).repeat(len(people))
    go = oriented_rotvec(yaws, roll)
    init = body.zero_params(B)
    if cfg.init_pose == "mean":
        init["pose"] = mean_pose(body)[None].expand(B, -1, -1).clone()
    init["global_orient"] = go
    init["shape"] = start_shapes(body, people, H, init["shape"])
    with torch.no_grad():
        out = body(init["pose"], init["shape"], go, torch.zeros(B, 3), layout=fit_layout)
    init["transl"] = initial_translation(out.keypoints, conf, target, K, depth0)
    per_kp = {"joint_class": torch.as_tensor(keypoint_classes(names)), "torso": torch.tensor([n in TORSO_JOINTS for n in names])}
    data = {"target": target, "conf": conf, "K": K, "scale": torch.as_tensor(sc, dtype=torch.float32),
            "depth0": depth0, "gravity_weight": gravity_weight(roll, cfg.priors.gravity_fade_deg)}
    data |= {k: v[None].expand(B, -1) for k, v in per_kp.items()}
    data |= cue_rows(people, cameras, fit_layout, valid.numpy(), H)  # people's own 3D, if any
    data |= height_rows(body, people, H)  # people's known heights, if any
    return FitProblem(fit_layout, data, init)
