"""The bundled ONNX models compute what mediapipe's tflite models compute (< 0.01 px, < 1e-2 else).

Runs only where a TFLite interpreter (ai-edge-litert or tensorflow) and the original tflite
files are at hand (the package and CI need neither, so it skips there). To run it::

    /tmp/bp/tfvenv/bin/pip install pytest          # the venv of detectors/convert_mediapipe.py
    /tmp/bp/tfvenv/bin/python detectors/convert_mediapipe.py --out /tmp/bp/models   # unpacks the tflite files
    /tmp/bp/tfvenv/bin/python -m pytest -q -s tests/detectors/test_blazepose_parity.py

or, without tensorflow (ai-edge-litert is a ~56 MB install; the selfie case then skips)::

    python3.11 -m venv /tmp/bp/litevenv
    /tmp/bp/litevenv/bin/pip install ai-edge-litert onnxruntime pytest "numpy<2"
    pip download --no-deps mediapipe==0.10.21 --python-version 311 --platform manylinux_2_28_x86_64 \
        --only-binary=:all: -d /tmp/bp/wheel && unzip -q -o /tmp/bp/wheel/*.whl 'mediapipe/modules/*' -d /tmp/bp/ex
    /tmp/bp/litevenv/bin/python -m pytest -q -s tests/detectors/test_blazepose_parity.py

The tflite files are looked up in ``$SMPLIFY_MEDIAPIPE_MODULES`` (a wheel's unpacked
``mediapipe/modules`` folder), default ``/tmp/bp/ex/mediapipe/modules``. The test needs only
numpy, onnxruntime and a TFLite interpreter (not smplify itself). The figures it prints (``-s``) are kept
in ``docs/benchmarks.md`` under "Detector".

``pose_landmark_segmentation.onnx`` is checked through ``pose_landmark_full.onnx`` (it reads two of
that model's outputs) against the tflite model's ``Identity_2``, compared as probabilities (the
logits reach +-1400 on noise). The TFLite interpreter cannot run ``selfie_segmentation.tflite``
(mediapipe's custom ``Convolution2DTransposeBias`` op): its reference is the file with that op
rewritten as the builtin ``TRANSPOSE_CONV`` + ``ADD`` (``detectors/convert_mediapipe.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

MODELS_DIR = Path(__file__).resolve().parents[2] / "detectors" / "models"
TFLITE_DIR = Path(os.environ.get("SMPLIFY_MEDIAPIPE_MODULES", "/tmp/bp/ex/mediapipe/modules"))

# onnx file, tflite file, input range, {output: (values per point, coordinates per point)} for
# pixel outputs
CASES = [
    ("pose_detection.onnx", "pose_detection/pose_detection.tflite", (-1.0, 1.0),
     {"Identity": (12, 12)}),
    ("pose_landmark_full.onnx", "pose_landmark/pose_landmark_full.tflite", (0.0, 1.0),
     {"Identity": (5, 2)}),
    ("hand_landmark_full.onnx", "hand_landmark/hand_landmark_full.tflite", (0.0, 1.0),
     {"Identity": (3, 2)}),
    ("palm_detection_full.onnx", "palm_detection/palm_detection_full.tflite", (0.0, 1.0),
     {"Identity": (18, 18)}),
    ("face_detection_short_range.onnx", "face_detection/face_detection_short_range.tflite", (-1.0, 1.0),
     {"regressors": (16, 16)}),
    ("face_landmark.onnx", "face_landmark/face_landmark.tflite", (0.0, 1.0),
     {"conv2d_21": (3, 2)}),
    ("selfie_segmentation.onnx", "selfie_segmentation/selfie_segmentation.tflite", (0.0, 1.0), {}),
]
SPLIT = {"pose_landmark_full.onnx": "pose_landmark_segmentation.onnx"}
PROBABILITY_LOGITS = {"Identity_2"}


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80, 80)))


def _tflite_module():
    """The TFLite interpreter module: ai-edge-litert (a ~30 MB wheel) or tensorflow's; else skip."""
    try:
        from ai_edge_litert import interpreter

        return interpreter
    except ImportError:
        tf = pytest.importorskip("tensorflow", reason="needs ai-edge-litert or tensorflow (see the docstring)")
        return type("tflite", (), {"Interpreter": tf.lite.Interpreter,
                                   "OpResolverType": tf.lite.experimental.OpResolverType})


def _reference_tflite(tfl: Path, tmp_path: Path) -> Path:
    """The tflite file itself, or (custom op) the file with it rewritten as builtin ops."""
    if "selfie" not in tfl.name:
        return tfl
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "convert_mediapipe", Path(__file__).resolve().parents[2] / "detectors" / "convert_mediapipe.py")
    conv = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conv)
    out = tmp_path / tfl.name
    try:
        assert conv.rewrite_transpose_conv_bias(str(tfl), str(out)) == 1
    except ImportError:
        pytest.skip("the custom-op rewrite reads the tflite flatbuffer with tensorflow's schema; "
                    "ai-edge-litert alone cannot")
    return out


def _inputs(shape, lo, hi, rng):
    """A uniform-noise input and a smooth, image-like one, in the model's value range."""
    noise = rng.uniform(lo, hi, shape).astype(np.float32)
    h, w = shape[1:3]
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    smooth = np.stack([np.sin(6 * xx + c) * np.cos(4 * yy - c) for c in range(3)], -1)
    smooth = (lo + (hi - lo) * (smooth + 1) / 2)[None].astype(np.float32)
    return [noise, smooth]


@pytest.mark.slow
@pytest.mark.parametrize("onnx_name, tflite_rel, value_range, pixel_outputs", CASES)
def test_onnx_matches_tflite(onnx_name, tflite_rel, value_range, pixel_outputs, tmp_path):
    tflite = _tflite_module()
    ort = pytest.importorskip("onnxruntime")
    tfl = TFLITE_DIR / tflite_rel
    if not tfl.is_file():
        pytest.skip(f"{tfl} not found (set SMPLIFY_MEDIAPIPE_MODULES)")
    tfl = _reference_tflite(tfl, tmp_path)
    it = tflite.Interpreter(
        model_path=str(tfl),
        experimental_op_resolver_type=tflite.OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES)
    it.allocate_tensors()
    d_in = it.get_input_details()[0]
    sess = ort.InferenceSession(str(MODELS_DIR / onnx_name), providers=["CPUExecutionProvider"])
    head = (ort.InferenceSession(str(MODELS_DIR / SPLIT[onnx_name]), providers=["CPUExecutionProvider"])
            if onnx_name in SPLIT else None)
    worst_px, worst_other = 0.0, 0.0
    for x in _inputs(tuple(d_in["shape"]), *value_range, np.random.default_rng(0)):
        it.set_tensor(d_in["index"], x)
        it.invoke()
        ref = {d["name"]: it.get_tensor(d["index"]) for d in it.get_output_details()}
        got = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {sess.get_inputs()[0].name: x})))
        if head is not None:
            feeds = {i.name: got[i.name] for i in head.get_inputs()}
            got.update(zip([o.name for o in head.get_outputs()], head.run(None, feeds)))
        assert set(ref) <= set(got), f"outputs {sorted(set(ref) - set(got))} missing from the ONNX files"
        for name in ref:
            val = got[name]
            diff = np.abs(val - ref[name])
            if name in PROBABILITY_LOGITS:
                diff = np.abs(_sigmoid(val) - _sigmoid(ref[name]))
            if name in pixel_outputs:
                per, ncoord = pixel_outputs[name]
                px = diff.reshape(-1, per)[:, :ncoord]  # the coordinates, in input pixels
                worst_px = max(worst_px, float(px.max()))
            else:
                worst_other = max(worst_other, float(diff.max()))
    print(f"{onnx_name}: max |onnx - tflite| = {worst_px:.2e} px (coordinates), "
          f"{worst_other:.2e} (other outputs)")
    assert worst_px < 0.01
    assert worst_other < 1e-2
