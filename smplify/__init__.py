"""smplify: fit 3D human bodies to photos and videos, SMPLify-style, on a laptop CPU.

Public API (more lands as the parts do): body models (:func:`load_body_model`), keypoint
layouts (:mod:`smplify.keypoints`), errors (:mod:`smplify.errors`).
"""

from smplify.errors import SmplifyError

__version__ = "0.1.0"

__all__ = ["SmplifyError", "__version__"]
