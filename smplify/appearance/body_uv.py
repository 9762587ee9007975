"""The texture layout of a body model: anny's MakeHuman UVs (``anny``, ``anny-hands-face``: the
same mesh), or those an SMPL-family file carries."""

from __future__ import annotations

import numpy as np

from smplify.appearance.anny_uv import anny_uv_layout
from smplify.appearance.smpl_uv import smpl_uv_layout
from smplify.appearance.uv_layout import UVLayout
from smplify.errors import ModelFileError

__all__ = ["body_uv_layout"]


def body_uv_layout(body) -> UVLayout:
    """The :class:`UVLayout` of ``body`` (a :class:`~smplify.body.base.BodyModel`).

    Raises:
        ModelFileError: the model has no texture coordinates (vertex colours still work).
    """
    faces = np.asarray(body.faces.detach().cpu().numpy() if hasattr(body.faces, "detach") else body.faces, np.int64)
    if str(getattr(body, "name", "")).startswith("anny"):  # anny and anny-hands-face share one mesh
        return anny_uv_layout(faces)
    source = getattr(body, "source", None)
    if source:
        return smpl_uv_layout(source, faces)
    raise ModelFileError(f"body model {getattr(body, 'name', type(body).__name__)!r} has no texture "
                         "coordinates, so no texture map can be made; use vertex colours instead")
