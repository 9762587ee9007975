"""Top-down ONNX pose models: person boxes -> affine crops -> SimCC or heatmap decoding.

Pipeline per image: person boxes (from the bundled BlazePose by default) are padded by 1.25 and
widened to the network's aspect ratio, each is warped to the input size with one affine map
(no rotation), normalised, run as a batch, decoded to input pixels, and mapped back to the image
with the inverse affine map. Coordinates follow mmpose: a heatmap cell ``j`` is input pixel
``j * stride`` (``j * W / (w - 1)`` for UDP heatmaps); a SimCC bin ``i`` is input pixel
``i / split_ratio``.
"""

from __future__ import annotations

import numpy as np

from smplify.detectors.base import Detector, as_bgr, sort_people
from smplify.detectors.onnx_model import OnnxModel, OnnxPoseConfig, normalise
from smplify.detectors.onnx_points3d import decode_points3d
from smplify.errors import ConfigError, ModelFileError
from smplify.keypoints import Keypoints2D

__all__ = ["TopDownOnnxDetector", "decode_simcc", "decode_heatmaps", "box_to_affine", "crop_people"]


def decode_simcc(simcc_x: np.ndarray, simcc_y: np.ndarray, split_ratio: float,
                 reduce: str = "min") -> tuple[np.ndarray, np.ndarray]:
    """Decode SimCC classification vectors (RTMPose).

    Args:
        simcc_x: ``(N, K, Wx)`` scores over x bins; ``simcc_y``: ``(N, K, Wy)`` over y bins.
        split_ratio: bins per input pixel (``Wx / input_width``, 2.0 for RTMPose).
        reduce: confidence from the two maxima: ``"min"`` (mmpose) or ``"mean"``.
    Returns:
        ``xy`` ``(N, K, 2)`` in input pixels and ``conf`` ``(N, K)`` (the raw maxima).
    """
    ix = simcc_x.argmax(-1)
    iy = simcc_y.argmax(-1)
    vx = simcc_x.max(-1)
    vy = simcc_y.max(-1)
    conf = np.minimum(vx, vy) if reduce == "min" else 0.5 * (vx + vy)
    xy = np.stack([ix, iy], -1).astype(np.float32) / np.float32(split_ratio)
    return xy, conf.astype(np.float32)


def decode_heatmaps(heatmaps: np.ndarray, input_size: tuple[int, int],
                    refine: str | None = "quarter", udp: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Decode keypoint heatmaps (ViTPose, HRNet).

    Args:
        heatmaps: ``(N, K, h, w)``.
        input_size: ``(W, H)`` of the network input; the stride is ``W / w`` and ``H / h``.
        refine: ``"quarter"`` (move a quarter cell towards the higher neighbour), ``"dark"``
            (log-parabola fit on the 3 cells around the peak along each axis, exact for
            Gaussian peaks), or ``None``.
        udp: unbiased data processing (ViTPose): cell ``j`` maps to ``j * W / (w - 1)``
            instead of ``j * W / w``.
    Returns:
        ``xy`` ``(N, K, 2)`` in input pixels and ``conf`` ``(N, K)`` (the peak values).
    """
    n, k, h, w = heatmaps.shape
    flat = heatmaps.reshape(n, k, -1)
    idx = flat.argmax(-1)
    conf = flat.max(-1).astype(np.float32)
    py, px = np.divmod(idx, w)
    xy = np.stack([px, py], -1).astype(np.float32)
    if refine:
        ni, ki = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")
        hm = heatmaps.astype(np.float64)
        if refine == "dark":
            hm = np.log(np.maximum(hm, 1e-10))
        for axis, (p, size) in enumerate(((px, w), (py, h))):
            inner = (p > 0) & (p < size - 1)
            lo = np.clip(p - 1, 0, size - 1)
            hi = np.clip(p + 1, 0, size - 1)
            if axis == 0:
                a, b, c = hm[ni, ki, py, lo], hm[ni, ki, py, px], hm[ni, ki, py, hi]
            else:
                a, b, c = hm[ni, ki, lo, px], hm[ni, ki, py, px], hm[ni, ki, hi, px]
            if refine == "dark":
                denom = a - 2 * b + c
                off = np.where(denom < -1e-12, -0.5 * (c - a) / np.where(denom < -1e-12, denom, -1.0), 0.0)
                off = np.clip(off, -0.5, 0.5)
            elif refine == "quarter":
                off = 0.25 * np.sign(c - a)
            else:
                raise ConfigError(f"unknown heatmap refinement {refine!r}; use 'quarter', 'dark' or None")
            xy[..., axis] += np.where(inner, off, 0.0).astype(np.float32)
    if udp:
        stride = np.array([input_size[0] / max(w - 1, 1), input_size[1] / max(h - 1, 1)], np.float32)
    else:
        stride = np.array([input_size[0] / w, input_size[1] / h], np.float32)
    return xy * stride, conf


def box_to_affine(box: np.ndarray, input_size: tuple[int, int], padding: float = 1.25) -> np.ndarray:
    """The ``(2, 3)`` affine map from image pixels to network input pixels for one person box.

    The box ``(x0, y0, x1, y1)`` is widened (or heightened) to the input's aspect ratio, scaled by
    ``padding`` and centred: ``x_in = s * (x - cx) + W / 2``, likewise for y.
    """
    w_in, h_in = input_size
    x0, y0, x1, y1 = (float(v) for v in box[:4])
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    bw, bh = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    aspect = w_in / h_in
    if bw > aspect * bh:
        bh = bw / aspect
    else:
        bw = bh * aspect
    s = w_in / (bw * padding)
    return np.array([[s, 0.0, 0.5 * w_in - s * cx], [0.0, s, 0.5 * h_in - s * cy]], np.float64)


def crop_people(image: np.ndarray, boxes: np.ndarray, input_size: tuple[int, int],
                padding: float = 1.25) -> tuple[np.ndarray, np.ndarray]:
    """Warp each box to the input size: ``(N, H, W, 3)`` uint8 crops and ``(N, 2, 3)`` affines."""
    import cv2

    mats = np.stack([box_to_affine(b, input_size, padding) for b in boxes]) if len(boxes) else np.zeros((0, 2, 3))
    crops = [cv2.warpAffine(image, m, input_size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=(0, 0, 0)) for m in mats]
    return (np.stack(crops) if crops else np.zeros((0, input_size[1], input_size[0], 3), np.uint8)), mats


def _invert(xy: np.ndarray, mat: np.ndarray) -> np.ndarray:
    s = np.array([mat[0, 0], mat[1, 1]])
    t = np.array([mat[0, 2], mat[1, 2]])
    return ((xy - t) / s).astype(np.float32)


class TopDownOnnxDetector(Detector):
    """A top-down ONNX pose model (SimCC or heatmaps) fed with person boxes.

    Args:
        model, config: from :class:`~smplify.detectors.onnx_model.OnnxModel` /
            :func:`~smplify.detectors.onnx_model.resolve_config`.
        box_provider: ``None`` (bundled BlazePose, created on first use), ``"image"`` (whole
            image), a :class:`Detector`, or a callable ``image -> (N, 4|5)`` array of
            ``x0, y0, x1, y1[, score]``.
        padding: box enlargement before cropping.
        min_conf: keypoint confidences below this become 0.
        refine: heatmap sub-cell refinement (see :func:`decode_heatmaps`).
        conf_reduce: SimCC confidence from the x and y maxima, ``"min"`` or ``"mean"``.
    """

    def __init__(self, model: OnnxModel, config: OnnxPoseConfig, *, box_provider=None, padding: float = 1.25,
                 min_conf: float = 0.0, refine: str | None = "quarter", conf_reduce: str = "min"):
        self.model, self.config = model, config
        self.layout = config.layout
        self.name = f"onnx:{model.path.name}"
        self.padding = float(padding)
        self.min_conf = float(min_conf)
        self.refine = refine
        self.conf_reduce = conf_reduce
        self._box_provider = box_provider
        self._box_detector = None

    def person_boxes(self, image: np.ndarray, image_path: str | None = None) -> np.ndarray:
        """``(N, 5)`` person boxes ``x0, y0, x1, y1, score`` in pixels, in the provider's order.

        A :class:`~smplify.detectors.base.Detector` gives them largest first; :meth:`detect`
        sorts its people by box area whatever the order here.
        """
        bp = self._box_provider
        if isinstance(bp, str) and bp == "image":
            h, w = image.shape[:2]
            return np.array([[0, 0, w, h, 1.0]], np.float32)
        if bp is None:
            if self._box_detector is None:
                from smplify.detectors.registry import create_detector

                try:
                    self._box_detector = create_detector("blazepose")
                except ConfigError as e:
                    raise ConfigError(f"{self.name} is a top-down model and needs person boxes from the bundled "
                                      f"BlazePose detector, which failed: {e}") from None
            bp = self._box_detector
        if hasattr(bp, "detect"):
            people = bp.detect(image, image_path=image_path)
            rows = [[*p.bbox, 1.0 if p.score is None else p.score] for p in people if p.bbox is not None]
            return np.asarray(rows, np.float32).reshape(-1, 5)
        if callable(bp):
            arr = np.asarray(bp(image), np.float32)
            arr = arr.reshape(-1, arr.shape[-1]) if arr.size else np.zeros((0, 5), np.float32)
            if arr.shape[1] == 4:
                arr = np.concatenate([arr, np.ones((len(arr), 1), np.float32)], 1)
            return arr[:, :5]
        raise ConfigError(f"box_provider must be None, 'image', a Detector or a callable, not {type(bp).__name__}")

    def _run(self, crops: np.ndarray) -> list[np.ndarray]:
        x = normalise(crops, self.config, self.model.input_dtype)
        fb = self.model.fixed_batch
        if fb is None:
            return self.model.run(x)
        if fb != 1:
            raise ModelFileError(f"ONNX model {self.model.path} has a fixed batch size of {fb}; export it with "
                                 f"batch 1 or a dynamic batch")
        outs = [self.model.run(x[i: i + 1]) for i in range(len(x))]
        return [np.concatenate([o[j] for o in outs]) for j in range(len(outs[0]))]

    def decode(self, outputs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Model outputs -> ``(N, K, 2)`` input pixels and ``(N, K)`` confidences."""
        cfg = self.config
        if cfg.format == "simcc":
            sx, sy = outputs[0], outputs[1]
            ratio = cfg.simcc_split_ratio or sx.shape[-1] / cfg.input_size[0]
            return decode_simcc(sx, sy, ratio, self.conf_reduce)
        return decode_heatmaps(outputs[0], cfg.input_size, self.refine, udp=cfg.format == "heatmap_udp")

    def detect(self, image: np.ndarray, *, image_path: str | None = None) -> list[Keypoints2D]:
        image = as_bgr(image)
        boxes = self.person_boxes(image, image_path)
        if len(boxes) == 0:
            return []
        crops, mats = crop_people(image, boxes, self.config.input_size, self.padding)
        outputs = self._run(crops)
        xy, conf = self.decode(outputs)
        k = len(conf[0])
        p3 = [None] * len(boxes)
        if self.config.points3d is not None:
            p3 = decode_points3d(outputs, self.config.points3d, self.layout, np.asarray(conf), self.model.path)
        people = []
        for i, (box, mat) in enumerate(zip(boxes, mats)):
            c = np.where(conf[i] < self.min_conf, 0.0, conf[i]) if self.min_conf > 0 else conf[i]
            people.append(Keypoints2D(self.layout, _invert(xy[i].reshape(k, 2), mat), c,
                                      bbox=box[:4], score=float(box[4]), points3d=p3[i]))
        return sort_people(people)

