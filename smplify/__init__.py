"""smplify: fit 3D human bodies to photos and videos, SMPLify-style, on a laptop CPU.

Public API: :func:`fit_image` (one photo), :func:`fit_keypoints` (keypoints you already have),
:func:`fit_video` / :func:`fit_videos` (videos and frame folders); body models in
:mod:`smplify.body` (``load_body_model``), keypoint layouts in :mod:`smplify.keypoints`, detectors
in :mod:`smplify.detectors`, priors in :mod:`smplify.priors`, files in :mod:`smplify.io`, errors in
:mod:`smplify.errors`.
"""

from smplify.errors import SmplifyError
from smplify.util import roma_import

roma_import.install()  # roma without torch._dynamo: about 0.9 s off every process's start


def __getattr__(name):
    # fit_image / fit_keypoints import torch and the fitter: load them on first use only.
    if name in ("fit_image", "fit_keypoints"):
        from smplify import api

        return getattr(api, name)
    if name in ("fit_video", "fit_videos"):
        from smplify import video

        return getattr(video, name)
    if name == "register_scan":
        from smplify.register.api import register_scan

        return register_scan
    raise AttributeError(f"module 'smplify' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = ["SmplifyError", "__version__", "fit_image", "fit_keypoints", "fit_video", "fit_videos", "register_scan"]
