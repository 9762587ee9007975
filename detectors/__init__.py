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

import importlib

__all__ = ["Detector", "read_image", "create_detector", "available_detectors"]

_LAZY = {
    "Detector": "smplify.detectors.base",
    "read_image": "smplify.detectors.base",
    "create_detector": "smplify.detectors.registry",
    "available_detectors": "smplify.detectors.registry",
}


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'smplify.detectors' has no attribute {name!r}")
    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
