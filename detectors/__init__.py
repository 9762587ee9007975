"""Pluggable 2D keypoint stage: bundled BlazePose ONNX, user ONNX models, annotation readers.

Public API (installed as ``smplify.detectors``):

- :class:`Detector`: the interface (``name``, ``layout``, ``detect(image, *, image_path=None)``
  -> list of :class:`~smplify.keypoints.Keypoints2D`, pixels);
- :func:`read_image`: an image file as ``(H, W, 3)`` uint8 BGR;
- :func:`create_detector` (a spec such as ``"blazepose"``, ``"onnx:model.onnx"``,
  ``"openpose:DIR"``) and :func:`available_detectors` (every spec this installation knows).

Attributes are imported lazily, so ``import smplify.detectors`` loads neither numpy, OpenCV nor
onnxruntime.
"""

from __future__ import annotations

from smplify._lazy import lazy_exports

__all__ = ["Detector", "read_image", "create_detector", "available_detectors"]

_LAZY = {
    "Detector": "smplify.detectors.base",
    "read_image": "smplify.util.images",
    "create_detector": "smplify.detectors.registry",
    "available_detectors": "smplify.detectors.registry",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
