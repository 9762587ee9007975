"""A detector for a user's ONNX pose model: top-down or bottom-up, as
:func:`~smplify.detectors.onnx_model.resolve_config` finds it (the decoders import
:mod:`~smplify.detectors.onnx_model`, so the factory that picks one lives apart from it)."""

from __future__ import annotations

import os

from smplify.detectors.onnx_model import OnnxModel, resolve_config
from smplify.errors import ConfigError

__all__ = ["create_onnx_detector"]


def create_onnx_detector(path: str | os.PathLike, *, layout: str | None = None, format: str | None = None,
                         input_size: tuple[int, int] | None = None, mean=None, std=None, rgb: bool | None = None,
                         simcc_split_ratio: float | None = None, box_provider=None, min_conf: float = 0.0,
                         score_threshold: float | None = None, threads: int | None = None):
    """A detector for the ONNX pose model at ``path`` (top-down or bottom-up, see module doc).

    Args:
        box_provider: top-down models only: where person boxes come from. ``None`` (the bundled
            BlazePose, created on first use), ``"image"`` (the whole image is one person), a
            :class:`~smplify.detectors.base.Detector`, or a callable ``image -> (N, 4|5)``
            array of ``x0, y0, x1, y1[, score]`` pixels.
        min_conf: keypoint confidences below this become 0.
        score_threshold: bottom-up models: the person score threshold (default 0.25).
    """
    model = OnnxModel(path, threads=threads)
    cfg = resolve_config(model, format=format, input_size=input_size, mean=mean, std=std, layout=layout,
                         rgb=rgb, simcc_split_ratio=simcc_split_ratio)
    if cfg.format == "yolo_pose":
        from smplify.detectors.onnx_bottomup import BottomUpOnnxDetector

        if box_provider is not None:
            raise ConfigError(f"ONNX model {path} is bottom-up (YOLO-pose): it finds people itself, "
                              f"box_provider does not apply")
        return BottomUpOnnxDetector(model, cfg, min_conf=min_conf,
                                    score_threshold=0.25 if score_threshold is None else score_threshold)
    from smplify.detectors.onnx_topdown import TopDownOnnxDetector

    return TopDownOnnxDetector(model, cfg, box_provider=box_provider, min_conf=min_conf)
