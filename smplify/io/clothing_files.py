"""Reading the clothing layers of ``--clothing`` back: ``person_<i>_clothing.npz`` beside a
``result.json`` (written by :mod:`smplify.io.clothing_outputs`) onto the result's people."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smplify.fitting.result import FitResult

__all__ = ["read_clothing", "CLOTHING_NPZ"]

#: The re-poseable file of person ``i``'s layer, beside ``result.json``.
CLOTHING_NPZ = "person_{}_clothing.npz"


def read_clothing(folder: str | os.PathLike, result: FitResult, body=None) -> FitResult:
    """``result`` with the layers of ``folder``'s ``person_<i>_clothing.npz`` files on its people
    (``PersonFit.clothing``, ``seconds`` NaN); ``vertices`` re-posed with ``body``, ``None`` without one.

    Raises:
        InputFileError: a layer file that does not decode, or is not the body's size.
    """
    import dataclasses

    import torch

    from smplify.errors import InputFileError
    from smplify.fitting.clothing import ClothingLayer, clothed_vertices

    people = list(result.people)
    for i, p in enumerate(people):
        f = Path(folder) / CLOTHING_NPZ.format(i)
        if not p.ok or not f.exists():
            continue
        try:
            with np.load(f, allow_pickle=False) as z:
                off, d = z["offsets"].astype(np.float32), z["normal_offsets"].astype(np.float32)
        except (OSError, KeyError, ValueError) as e:
            raise InputFileError(f"cannot read {str(f)!r} ({e}); delete it to read the body result alone") from None
        if off.shape != (len(d), 3) or (body is not None and len(d) != body.num_vertices):
            raise InputFileError(f"{str(f)!r} holds {len(d)} offsets, not one per vertex of the body "
                                 f"model; delete it to read the body result alone")
        verts = None
        if body is not None:
            p_t = {k: torch.as_tensor(v)[None] for k, v in p.params().items()}
            verts = clothed_vertices(body, p_t, torch.as_tensor(off)).numpy()
        people[i] = dataclasses.replace(p, clothing=ClothingLayer(off, d, verts, float("nan")))
    return dataclasses.replace(result, people=tuple(people))
