"""Load a user's ONNX pose model and work out how to feed it and decode it.

Settings are resolved in this order, later ones winning:

1. the model itself: the input shape ``(N, 3, H, W)`` (or NHWC) gives the input size; the output
   shapes give the format (two rank-3 outputs: SimCC; one rank-4 output: heatmaps; one rank-3
   output of ``5 + 3K`` (or ``6 + 3K``, NMS already applied) channels: YOLO-pose) and the number
   of keypoints, hence the layout (17 -> ``coco17``, 133 -> ``wholebody133``, ...);
2. the model's metadata properties (``onnx.helper.set_model_props``): ``format``
   (``simcc`` / ``heatmap`` / ``heatmap_udp`` / ``yolo_pose``), ``layout``, ``input_size`` (``"192x256"`` or
   ``"[192, 256]"``, width first), ``mean`` and ``std`` (``"123.675,116.28,103.53"``, 0-255
   pixel units, in the model's channel order), ``color`` (``rgb`` / ``bgr``),
   ``simcc_split_ratio``;
3. the caller's arguments (the CLI's ``--detector-*`` flags).

Defaults: top-down models use ImageNet normalisation in RGB (mean 123.675, 116.28, 103.53; std
58.395, 57.12, 57.375, as RTMPose, ViTPose and HRNet in mmpose); YOLO-pose uses RGB / 255.
A uint8 input is fed raw pixels (no normalisation).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from smplify.errors import ConfigError, ModelFileError

__all__ = ["OnnxModel", "OnnxPoseConfig", "resolve_config",
           "normalise", "IMAGENET_MEAN", "IMAGENET_STD", "FORMATS"]

IMAGENET_MEAN = (123.675, 116.28, 103.53)
IMAGENET_STD = (58.395, 57.12, 57.375)
FORMATS = ("simcc", "heatmap", "heatmap_udp", "yolo_pose")
_FORMAT_ALIASES = {"rtmpose": "simcc", "simcc": "simcc", "heatmap": "heatmap", "heatmaps": "heatmap",
                   "vitpose": "heatmap_udp", "udp": "heatmap_udp", "heatmap_udp": "heatmap_udp",
                   "hrnet": "heatmap", "yolo": "yolo_pose", "yolo_pose": "yolo_pose",
                   "yolo-pose": "yolo_pose", "yolov8-pose": "yolo_pose"}


class OnnxModel:
    """An onnxruntime session on CPU plus what its graph says about inputs and outputs.

    Attributes:
        path: the model file.
        input_name, input_shape (ints, or ``None`` for dynamic dims), input_dtype (numpy dtype).
        nchw: whether the image input is ``(N, 3, H, W)`` (else ``(N, H, W, 3)``).
        output_names, output_shapes: as the graph declares them (``None`` for dynamic dims).
        metadata: the model's custom metadata properties (str -> str).
    """

    def __init__(self, path: str | os.PathLike, *, threads: int | None = None):
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise ModelFileError(f"ONNX model {str(self.path)!r} does not exist; check the path")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.path), sess_options=opts,
                                                providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ModelFileError(f"cannot load ONNX model {str(self.path)!r}: {msg}; "
                                 f"is it a valid .onnx file?") from None
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise ModelFileError(f"ONNX model {self.path} has {len(inputs)} inputs "
                                 f"({', '.join(i.name for i in inputs)}); a pose model takes one image input")
        inp = inputs[0]
        self.input_name = inp.name
        self.input_shape = tuple(d if isinstance(d, int) and d > 0 else None for d in inp.shape)
        self.input_dtype = {"tensor(float)": np.float32, "tensor(float16)": np.float16,
                            "tensor(uint8)": np.uint8, "tensor(double)": np.float64}.get(inp.type)
        if self.input_dtype is None or len(self.input_shape) != 4:
            raise ModelFileError(f"ONNX model {self.path}: input {inp.name!r} is {inp.type} {list(inp.shape)}, "
                                 f"expected a float or uint8 image tensor (N, 3, H, W) or (N, H, W, 3)")
        self.nchw = not (self.input_shape[3] == 3 and self.input_shape[1] != 3)
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.output_shapes = [tuple(d if isinstance(d, int) and d > 0 else None for d in o.shape)
                              for o in self.session.get_outputs()]
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map or {})

    @property
    def fixed_batch(self) -> int | None:
        """The input's batch size when the graph fixes it, else ``None``."""
        return self.input_shape[0]

    def input_size(self) -> tuple[int, int] | None:
        """``(W, H)`` from the input shape, or ``None`` when it is dynamic."""
        h, w = (self.input_shape[2], self.input_shape[3]) if self.nchw else (self.input_shape[1], self.input_shape[2])
        return (w, h) if w and h else None

    def run(self, batch: np.ndarray) -> list[np.ndarray]:
        """Run on ``batch`` ``(N, H, W, 3)`` (converted to the model's layout and dtype)."""
        x = np.transpose(batch, (0, 3, 1, 2)) if self.nchw else batch
        x = np.ascontiguousarray(x.astype(self.input_dtype, copy=False))
        try:
            return [np.asarray(o) for o in self.session.run(None, {self.input_name: x})]
        except Exception as e:
            msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ModelFileError(f"ONNX model {self.path} failed on an input of shape {list(x.shape)}: {msg}; "
                                 f"check --detector-input-size") from None


@dataclasses.dataclass(frozen=True)
class OnnxPoseConfig:
    """How to feed and decode a pose model.

    Attributes:
        format: ``"simcc"``, ``"heatmap"`` (MSRA codec: cell ``j`` is input pixel ``j * stride``,
            as HRNet in mmpose), ``"heatmap_udp"`` (UDP codec: ``j * (W_in / (w - 1))``, as
            ViTPose) or ``"yolo_pose"``.
        input_size: ``(W, H)`` network input in pixels.
        mean, std: per-channel normalisation in 0-255 units, in the model's channel order.
        rgb: whether the model takes RGB (else BGR) channels.
        layout: keypoint layout name of the outputs.
        simcc_split_ratio: SimCC bins per input pixel (``None`` = from the output length).
        points3d: the model's 3D keypoint output, or ``None`` (see
            :mod:`smplify.detectors.onnx_points3d`; top-down models only).
    """

    format: str
    input_size: tuple[int, int]
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    rgb: bool
    layout: str
    simcc_split_ratio: float | None = None
    points3d: "Points3DOutput | None" = None


def _parse_numbers(text: str, n: int | None, key: str, path) -> tuple[float, ...]:
    s = str(text).strip()
    try:
        vals = json.loads(s) if s.startswith("[") else [float(v) for v in s.replace("x", ",").split(",")]
        vals = tuple(float(v) for v in (vals if isinstance(vals, list) else [vals]))
    except (ValueError, TypeError):
        raise ModelFileError(f"ONNX model {path}: metadata {key}={text!r} is not a list of numbers") from None
    if n is not None and len(vals) != n:
        raise ModelFileError(f"ONNX model {path}: metadata {key}={text!r} has {len(vals)} values, expected {n}")
    return vals


def _format_of_shapes(shapes: list[tuple]) -> str | None:
    ranks = [len(s) for s in shapes]
    if len(shapes) >= 2 and ranks[0] == 3 and ranks[1] == 3:
        return "simcc"
    if ranks and ranks[0] == 4:
        return "heatmap"
    if len(shapes) == 1 and ranks[0] == 3:
        return "yolo_pose"
    return None


def _yolo_channels(shape: tuple) -> int | None:
    """The channel count ``5 + 3K`` (or ``6 + 3K``) of a YOLO-pose output ``(N, C, A)`` / ``(N, A, C)``."""
    a, b = shape[1], shape[2]

    def ok(c):
        return c is not None and 8 <= c <= 6 + 3 * 133 and ((c - 5) % 3 == 0 or (c - 6) % 3 == 0)

    if ok(a) and (b is None or not ok(b) or b > a):
        return a
    return b if ok(b) else None


def resolve_config(model: OnnxModel, *, format: str | None = None, input_size=None, mean=None, std=None,
                   layout: str | None = None, rgb: bool | None = None,
                   simcc_split_ratio: float | None = None) -> OnnxPoseConfig:
    """Settings for ``model`` from its graph, then metadata, then these arguments (see module doc)."""
    from smplify.detectors.mmpose_json import layout_for_count
    from smplify.keypoints import get_layout

    md = {k.lower(): v for k, v in model.metadata.items()}
    fmt = format or md.get("format")
    if fmt is not None:
        key = str(fmt).lower()
        if key not in _FORMAT_ALIASES:
            raise ConfigError(f"ONNX model {model.path}: unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
        fmt = _FORMAT_ALIASES[key]
    size = model.input_size()
    if "input_size" in md:
        size = tuple(int(v) for v in _parse_numbers(md["input_size"], 2, "input_size", model.path))
    if input_size is not None:
        size = tuple(int(v) for v in input_size)
    shapes = list(model.output_shapes)
    if fmt is None:
        fmt = _format_of_shapes(shapes)
    needs_probe = fmt is None or any(d is None for d in shapes[0][1:])
    if needs_probe:  # dynamic shapes: run once on a blank image to see the real ones
        probe = size or ((640, 640) if fmt == "yolo_pose" else (192, 256))
        outs = model.run(np.zeros((1, probe[1], probe[0], 3), np.float32))
        shapes = [o.shape for o in outs]
        fmt = fmt or _format_of_shapes(shapes)
    if fmt is None:
        raise ConfigError(f"ONNX model {model.path}: cannot tell its output format from shapes {shapes}; "
                          f"pass --detector-format ({', '.join(FORMATS)})")
    if size is None:
        size = (640, 640) if fmt == "yolo_pose" else (192, 256)
    if fmt == "yolo_pose":
        c = _yolo_channels(tuple(shapes[0]))
        if c is None:
            raise ConfigError(f"ONNX model {model.path}: output shape {tuple(shapes[0])} is not YOLO-pose "
                              f"(N, 5 + 3K, anchors); check --detector-format")
        k = (c - 5) // 3 if (c - 5) % 3 == 0 else (c - 6) // 3
    else:
        k = shapes[0][1]
    lay = layout or md.get("layout")
    lay = get_layout(lay).name if lay else layout_for_count(int(k), f"ONNX model {model.path}")
    if len(get_layout(lay)) != k:
        raise ConfigError(f"ONNX model {model.path} outputs {k} keypoints, layout {lay} has "
                          f"{len(get_layout(lay))}; pass the right --detector-layout")
    if rgb is None:
        rgb = str(md.get("color", "rgb")).lower() != "bgr"
    d_mean, d_std = (IMAGENET_MEAN, IMAGENET_STD) if fmt != "yolo_pose" else ((0.0, 0.0, 0.0), (255.0,) * 3)
    m = tuple(mean) if mean is not None else (_parse_numbers(md["mean"], 3, "mean", model.path) if "mean" in md else d_mean)
    s = tuple(std) if std is not None else (_parse_numbers(md["std"], 3, "std", model.path) if "std" in md else d_std)
    if any(v <= 0 for v in s):
        raise ConfigError(f"ONNX model {model.path}: std {s} must be positive")
    ratio = simcc_split_ratio
    if ratio is None and "simcc_split_ratio" in md:
        ratio = _parse_numbers(md["simcc_split_ratio"], 1, "simcc_split_ratio", model.path)[0]
    from smplify.detectors.onnx_points3d import find_points3d_output

    p3 = find_points3d_output(list(model.output_names), md, model.path)
    if p3 is not None and fmt == "yolo_pose":
        raise ConfigError(f"ONNX model {model.path}: 3D outputs are read from top-down models only, "
                          f"not YOLO-pose; remove its points3d output or metadata")
    return OnnxPoseConfig(fmt, (int(size[0]), int(size[1])), tuple(float(v) for v in m),
                          tuple(float(v) for v in s), bool(rgb), lay, ratio, p3)


def normalise(images: np.ndarray, cfg: OnnxPoseConfig, dtype) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 BGR crops -> the model's input values (channels last)."""
    x = images[..., ::-1] if cfg.rgb else images
    if dtype == np.uint8:
        return np.ascontiguousarray(x)
    x = x.astype(np.float32)
    return (x - np.asarray(cfg.mean, np.float32)) / np.asarray(cfg.std, np.float32)
