"""smplify: fit 3D human bodies to photos and videos, SMPLify-style, on a laptop CPU.

Public API (more lands as the parts do): body models (:func:`load_body_model`), keypoint
layouts (:mod:`smplify.keypoints`), errors (:mod:`smplify.errors`).
"""

from smplify.errors import SmplifyError


def __getattr__(name):
    # fit_image / fit_keypoints import torch and the fitter: load them on first use only.
    if name in ("fit_image", "fit_keypoints"):
        from smplify import api

        return getattr(api, name)
    raise AttributeError(f"module 'smplify' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = ["SmplifyError", "__version__", "fit_image", "fit_keypoints"]
