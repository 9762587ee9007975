"""The height prior: the body's standing height against the person's known height, or against
adults' heights by sex (:mod:`smplify.priors.height_prior`).

From 2D keypoints alone a body's size and its distance trade off almost exactly (twice the size,
twice as far), so whatever prices the size fixes the depth. The shape prior's pull towards
anny's population-centre phenotype alone gives every person its 1.63 m; this term prices the
stature itself, in metres, by published adult statistics, or tightly around a height the user
gives (:attr:`Keypoints2D.height <smplify.keypoints.Keypoints2D.height>`, data row ``height_m
(B,)``, NaN where unknown).

The stature (:func:`smplify.body.stature.stature`) is linearised about each stage's starting
shape (``height0 (B,)``, ``height_grad (B, S)``, ``shape0 (B, S)``, made once per stage in
:meth:`Height.prepare`): per evaluation the term costs a dot product instead of the shape's
blendshape coefficients; anny's stature is piecewise linear in its phenotypes, and the four
stages, the flips' refit and the polish each linearise again where the last one ended.
"""

from __future__ import annotations

import torch

from smplify.fitting.objective import Term

__all__ = ["Height", "USER_HEIGHT_SD_M", "height_target"]

#: The spread allowed around a height the user gives (metres): a measured height, with or
#: without shoes and posture, is good to about this.
USER_HEIGHT_SD_M = 0.005


def height_target(shape: torch.Tensor, known: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(mean, sd)`` ``(B,)`` metres: the user's height (``known (B,)``, NaN where unknown) with
    :data:`USER_HEIGHT_SD_M`, else adults' stature for the body's ``gender`` (``shape[:, 0]``)."""
    from smplify.priors.height_prior import height_stats

    mu, sd = height_stats(shape[:, 0])
    if known is not None:
        have = torch.isfinite(known)
        mu = torch.where(have, known, mu)
        sd = torch.where(have, torch.full_like(sd, USER_HEIGHT_SD_M), sd)
    return mu, sd


class Height(Term):
    """``weight * 0.5 * ((h - mu) / sd)^2`` per problem, ``h`` the stature (linearised, see the
    module docstring), ``mu, sd`` from :func:`height_target`; in the stages that fit the shape."""

    name = "height"

    def __init__(self, body=None):
        self.body = body

    def build(self, body, cfg):
        from smplify.body.stature import supports_stature

        if not supports_stature(body):
            return None, "off (the body model has no shaped rest mesh to measure)"
        return Height(body), "on"

    def prepare(self, stage, cfg, prob, free):
        from smplify.body.stature import stature

        if "shape" not in free:
            return None
        with torch.enable_grad():
            shape = prob.init["shape"].detach().float().clone().requires_grad_(True)
            h = stature(self.body, shape)
            (grad,) = torch.autograd.grad(h.sum(), shape)
        return {"height0": h.detach(), "height_grad": grad, "shape0": shape.detach()}

    def energy(self, ev, weight):
        d = ev.data
        shape = ev.params["shape"]
        h = d["height0"] + ((shape - d["shape0"]) * d["height_grad"]).sum(-1)
        mu, sd = height_target(shape, d["height_m"] if "height_m" in d else None)
        z = (h - mu) / sd
        return weight * 0.5 * z * z


def height_rows(body, people, repeat: int) -> dict[str, torch.Tensor]:
    """``{"height_m": (P * repeat,)}`` the people's known heights (NaN where unknown, each
    repeated ``repeat`` times, person-major), or ``{}`` when nobody's is known."""
    hs = [getattr(kp, "height", None) for kp in people]
    if all(h is None for h in hs):
        return {}
    return {"height_m": torch.tensor([float("nan") if h is None else h for h in hs],
                                     dtype=torch.float32).repeat_interleave(repeat)}


def size_factor(body, kp) -> float:
    """How much larger than the model's default body a person of known height is (1 when the
    height is unknown or the body cannot be measured): the similar-triangles depth scales by it."""
    from smplify.body.stature import default_stature, supports_stature

    h = getattr(kp, "height", None)
    return 1.0 if h is None or not supports_stature(body) else h / default_stature(body)


def start_shapes(body, people, repeat: int, shape: torch.Tensor) -> torch.Tensor:
    """``shape (P * repeat, S)`` with the rows of people of known height started at that height
    (:func:`smplify.body.stature.shape_for_height`)."""
    from smplify.body.stature import shape_for_height, supports_stature

    if not supports_stature(body) or "height" not in getattr(body, "shape_names", ()):
        return shape
    shape = shape.clone()
    for i, kp in enumerate(people):
        if getattr(kp, "height", None) is not None:
            shape[i * repeat:(i + 1) * repeat] = shape_for_height(body, kp.height)
    return shape


def depth_sd(body, shape: torch.Tensor, known: torch.Tensor | None, depth: torch.Tensor) -> torch.Tensor:
    """``(P,)`` metres: the spread of each person's depth ``depth (P,)`` that their size's
    uncertainty leaves, ``depth * sd / stature`` (size and distance scale together under a
    fixed 2D), with ``sd`` the height prior's (:func:`height_target`); NaN where the body cannot
    be measured."""
    from smplify.body.stature import stature, supports_stature

    if not supports_stature(body):
        return torch.full_like(depth, float("nan"))
    with torch.no_grad():
        h = stature(body, shape)
        _, sd = height_target(shape, known)
    return depth * sd / h
