"""A body's standing height (stature) as a differentiable function of its shape.

Stature is measured on the shaped rest mesh (anny's rest pose stands with straight legs, the
head level): the highest point of the head minus the lowest point of the soles, along the model's
vertical (``y``). Only the few vertices that can be the highest or the lowest for some shape are
evaluated (:func:`_candidates`: the extremes over the corners of the phenotype box), so it costs a
``(B, S) @ (S, 3 C)`` product rather than the whole mesh.
"""

from __future__ import annotations

import itertools
import weakref

import torch

__all__ = ["supports_stature", "stature", "default_stature"]

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # body -> {what: value}


def _cache(body) -> dict:
    if body not in _CACHE:
        _CACHE[body] = {}
    return _CACHE[body]


def supports_stature(body) -> bool:
    """Whether ``body`` exposes a shaped rest mesh (anny: ``template``, ``blendshapes``,
    ``shape_to_coeffs``)."""
    return all(hasattr(body, a) for a in ("template", "blendshapes", "shape_to_coeffs"))


def _rest_y(body, shape: torch.Tensor, cols: torch.Tensor | None = None) -> torch.Tensor:
    """``(B, V or C)`` rest-mesh heights ``y`` (metres, model frame, +y down) of every vertex or of
    vertices ``cols``."""
    V = body.template.shape[0]
    bs = body.blendshapes.view(-1, V, 3)[..., 1]          # (S, V)
    t = body.template[:, 1]
    if cols is not None:
        bs, t = bs[:, cols], t[cols]
    return t + body.shape_to_coeffs(shape) @ bs


def _candidates(body) -> torch.Tensor:
    """Indices of the vertices that are the top of the head or the bottom of a sole for some
    corner of the phenotype box (every phenotype at 0 or 1, local changes at -1, 0 or +1 for
    the lengths)."""
    cache = _cache(body)
    if "stature_candidates" not in cache:
        n = body.shape_default.shape[0]
        corners = []
        for bits in itertools.product((0.0, 1.0), repeat=6):
            for loc in (-1.0, 0.0, 1.0):
                s = body.shape_default.clone()
                s[:6] = torch.tensor(bits)
                s[6:n] = loc
                corners.append(s)
        with torch.no_grad():
            y = torch.cat([_rest_y(body, c) for c in torch.stack(corners).split(32)])
        top = torch.topk(-y, 3, dim=1).indices.reshape(-1)
        bottom = torch.topk(y, 3, dim=1).indices.reshape(-1)
        cache["stature_candidates"] = torch.unique(torch.cat([top, bottom]))
    return cache["stature_candidates"]


def stature(body, shape: torch.Tensor) -> torch.Tensor:
    """``(B,)`` standing height in metres of the bodies of ``shape (B, S)`` (differentiable)."""
    cache = _cache(body)
    if "stature_rows" not in cache:
        cols = _candidates(body)
        V = body.template.shape[0]
        cache["stature_rows"] = (body.template[cols, 1].clone(),
                                 body.blendshapes.view(-1, V, 3)[:, cols, 1].contiguous())
    t, bs = cache["stature_rows"]
    y = t + body.shape_to_coeffs(shape) @ bs
    return y.amax(-1) - y.amin(-1)


def default_stature(body) -> float:
    """The stature of the model's default shape, metres."""
    cache = _cache(body)
    if "default_stature" not in cache:
        with torch.no_grad():
            cache["default_stature"] = float(stature(body, body.shape_default[None].float())[0])
    return cache["default_stature"]


def shape_for_height(body, height_m: float) -> torch.Tensor:
    """``(S,)`` the model's default shape with its ``height`` phenotype set so that the stature
    is ``height_m`` (bisection; clipped to the phenotype's range)."""
    i = list(body.shape_names).index("height")
    lo, hi = float(body.shape_low[i]), float(body.shape_high[i])
    s = body.shape_default.float().clone()
    with torch.no_grad():
        for _ in range(30):
            s[i] = 0.5 * (lo + hi)
            if float(stature(body, s[None])[0]) < height_m:
                lo = float(s[i])
            else:
                hi = float(s[i])
    return s
