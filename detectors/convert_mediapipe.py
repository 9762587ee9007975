"""Convert mediapipe 0.10.21's pose, hand, face and segmentation tflite models to the bundled ONNX files.

This is a one-off maintainer script; the smplify package never imports it and never needs
TensorFlow. Reproduce the committed ``detectors/models/*.onnx`` with (Python 3.11, x86_64 Linux)::

    python3.11 -m venv /tmp/bp/tfvenv
    /tmp/bp/tfvenv/bin/pip install "tensorflow-cpu==2.15.1" "tf2onnx==1.16.1" "onnx==1.16.2" \\
        "numpy<2" onnxruntime
    /tmp/bp/tfvenv/bin/python detectors/convert_mediapipe.py --out detectors/models

Without ``--wheel`` the script runs ``pip download --no-deps mediapipe==0.10.21`` (the manylinux
x86_64 cp311 wheel; the tflite files inside it are the same on every platform) into
``--work`` (default ``/tmp/bp``) and unpacks the tflite files from it. Steps per model:

1. *Densify*: ``pose_detection.tflite`` stores 38 of its weight tensors sparse (``DENSIFY`` ops),
   which tf2onnx rejects. The TFLite interpreter (XNNPACK delegate OFF: with it the interpreter
   hands back repacked, silently wrong weights) evaluates each ``DENSIFY`` output; the script
   writes those dense tensors back into the flatbuffer as constant buffers and drops the
   ``DENSIFY`` ops. The result computes the same function.
2. *Convert*: ``python -m tf2onnx.convert --tflite ... --opset 13``. Inputs stay NHWC float32.
   Before that, mediapipe's custom ``Convolution2DTransposeBias`` op (``selfie_segmentation``)
   is rewritten as the builtin ``TRANSPOSE_CONV`` + ``ADD`` (:func:`rewrite_transpose_conv_bias`).
3. *Split*: the landmark model's segmentation head (``Identity_2``) goes to its own file,
   ``pose_landmark_segmentation.onnx``; ``pose_landmark_full.onnx`` outputs the two tensors the
   head reads besides its own outputs. onnxruntime runs every node of a graph whatever outputs
   are fetched, so the detector pays for the mask only when it runs the head.
4. *Store float16*: tf2onnx writes the (float16) tflite weights as float32; each weight that
   float16 holds exactly goes back to float16 with a ``Cast`` node (lossless, half the size).
5. *Check*: the ONNX model and the tflite model get the same random input; the largest output
   difference is printed (see also ``tests/detectors/test_blazepose_parity.py``). The TFLite
   interpreter cannot run ``selfie_segmentation.tflite`` itself (the custom op); its reference
   is the rewritten tflite file.

tf2onnx numbers its node names differently from run to run, so two runs give files that differ
in bytes (and sha256) but compute the same values.

The output folder gets the ``.onnx`` files, ``LICENSE.mediapipe`` (mediapipe's Apache-2.0 licence,
from the wheel) and ``NOTICE`` (what was converted, from which wheel, with sha256 sums).
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["MODELS", "densify_tflite", "convert", "main"]

MEDIAPIPE_VERSION = "0.10.21"

# onnx name -> (path inside the wheel, tflite output names to keep (None = all), split), where
# split = (onnx name, outputs): the subgraph that only those outputs need goes to a file of its
# own, which reads the tensors it needs from extra outputs of the first file. So the detector
# computes the landmark model's segmentation head only when it is asked for a mask.
MODELS: dict[str, tuple[str, tuple[str, ...] | None, tuple[str, tuple[str, ...]] | None]] = {
    "pose_detection.onnx": ("mediapipe/modules/pose_detection/pose_detection.tflite", None, None),
    # Identity: 39x5 landmarks, Identity_1: pose flag, Identity_3: 64x64x39 heatmap,
    # Identity_4: 39x3 world landmarks; Identity_2: 256x256 segmentation logits (split off).
    "pose_landmark_full.onnx": ("mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
                                ("Identity", "Identity_1", "Identity_3", "Identity_4"),
                                ("pose_landmark_segmentation.onnx", ("Identity_2",))),
    "hand_landmark_full.onnx": ("mediapipe/modules/hand_landmark/hand_landmark_full.tflite", None, None),
    "palm_detection_full.onnx": ("mediapipe/modules/palm_detection/palm_detection_full.tflite", None, None),
    "face_detection_short_range.onnx": (
        "mediapipe/modules/face_detection/face_detection_short_range.tflite", None, None),
    "face_landmark.onnx": ("mediapipe/modules/face_landmark/face_landmark.tflite", None, None),
    "selfie_segmentation.onnx": ("mediapipe/modules/selfie_segmentation/selfie_segmentation.tflite",
                                 None, None),
}


def _interpreter(model_path: str | None = None, model_content: bytes | None = None, **kw):
    import tensorflow as tf

    return tf.lite.Interpreter(
        model_path=model_path, model_content=model_content,
        experimental_op_resolver_type=tf.lite.experimental.OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES,
        **kw)


def densify_tflite(src: str, dst: str) -> int:
    """Rewrite ``src`` with its ``DENSIFY`` ops replaced by dense constant tensors; returns their count."""
    from tensorflow.lite.python import schema_py_generated as schema
    from tensorflow.lite.tools import flatbuffer_utils as fbu

    model = fbu.read_model(src)
    densify_codes = {i for i, oc in enumerate(model.operatorCodes)
                     if max(oc.builtinCode, oc.deprecatedBuiltinCode) == schema.BuiltinOperator.DENSIFY}
    if not densify_codes:
        Path(dst).write_bytes(Path(src).read_bytes())
        return 0
    it = _interpreter(model_path=src, experimental_preserve_all_tensors=True)
    it.allocate_tensors()
    for d in it.get_input_details():
        it.set_tensor(d["index"], np.zeros(d["shape"], d["dtype"]))
    it.invoke()
    n = 0
    for sg in model.subgraphs:
        keep = []
        for op in sg.operators:
            if op.opcodeIndex not in densify_codes:
                keep.append(op)
                continue
            sparse_idx, dense_idx = int(op.inputs[0]), int(op.outputs[0])
            dense = np.ascontiguousarray(it.get_tensor(dense_idx))
            buf = schema.BufferT()
            buf.data = np.frombuffer(dense.tobytes(), np.uint8)
            model.buffers.append(buf)
            # The sparse tensor is unused from now on, but tf2onnx reads every constant: give
            # it the dense data too, so its buffer matches its shape.
            for idx in (dense_idx, sparse_idx):
                sg.tensors[idx].buffer = len(model.buffers) - 1
            sg.tensors[sparse_idx].sparsity = None
            n += 1
        sg.operators = keep
    fbu.write_model(model, dst)
    return n


def rewrite_transpose_conv_bias(src: str, dst: str) -> int:
    """Replace mediapipe's custom ``Convolution2DTransposeBias`` ops by ``TRANSPOSE_CONV`` + ``ADD``.

    ``selfie_segmentation.tflite`` ends in that custom op, which neither the TFLite interpreter
    nor tf2onnx knows. Its inputs are (input, weights ``(O, H, W, I)``, bias ``(O,)``) and its
    custom options the raw ``TfLiteTransposeConvParams`` struct (int32 padding: 1 = SAME,
    2 = VALID; stride_w; stride_h): exactly a builtin ``TRANSPOSE_CONV`` followed by adding the
    bias. Returns the number of ops replaced.
    """
    from tensorflow.lite.python import schema_py_generated as schema
    from tensorflow.lite.tools import flatbuffer_utils as fbu

    model = fbu.read_model(src)
    custom = {i for i, oc in enumerate(model.operatorCodes)
              if oc.customCode == b"Convolution2DTransposeBias"}
    if not custom:
        Path(dst).write_bytes(Path(src).read_bytes())
        return 0

    def opcode(builtin: int) -> int:
        for i, oc in enumerate(model.operatorCodes):
            if max(oc.builtinCode, oc.deprecatedBuiltinCode) == builtin and not oc.customCode:
                return i
        oc = schema.OperatorCodeT()
        oc.builtinCode = builtin
        oc.deprecatedBuiltinCode = min(builtin, 127)
        oc.version = 1
        model.operatorCodes.append(oc)
        return len(model.operatorCodes) - 1

    n = 0
    for sg in model.subgraphs:
        ops = []
        for op in sg.operators:
            if op.opcodeIndex not in custom:
                ops.append(op)
                continue
            x, w, bias = (int(i) for i in op.inputs)
            out = int(op.outputs[0])
            pad, stride_w, stride_h = np.frombuffer(bytes(op.customOptions)[:12], np.int32)
            shape = np.asarray(sg.tensors[out].shape, np.int32)
            buf = schema.BufferT()
            buf.data = np.frombuffer(shape.tobytes(), np.uint8)
            model.buffers.append(buf)
            t_shape = schema.TensorT()
            t_shape.shape, t_shape.type = np.array([4], np.int32), schema.TensorType.INT32
            t_shape.buffer, t_shape.name = len(model.buffers) - 1, sg.tensors[out].name + b"_shape"
            t_mid = schema.TensorT()
            t_mid.shape, t_mid.type = sg.tensors[out].shape, sg.tensors[out].type
            t_mid.buffer, t_mid.name = 0, sg.tensors[out].name + b"_nobias"
            sg.tensors += [t_shape, t_mid]
            i_shape, i_mid = len(sg.tensors) - 2, len(sg.tensors) - 1
            opts = schema.TransposeConvOptionsT()
            opts.padding = schema.Padding.SAME if pad == 1 else schema.Padding.VALID
            opts.strideW, opts.strideH = int(stride_w), int(stride_h)
            tconv = schema.OperatorT()
            tconv.opcodeIndex = opcode(schema.BuiltinOperator.TRANSPOSE_CONV)
            tconv.inputs, tconv.outputs = [i_shape, w, x], [i_mid]
            tconv.builtinOptionsType = schema.BuiltinOptions.TransposeConvOptions
            tconv.builtinOptions = opts
            add = schema.OperatorT()
            add.opcodeIndex = opcode(schema.BuiltinOperator.ADD)
            add.inputs, add.outputs = [i_mid, bias], [out]
            add.builtinOptionsType = schema.BuiltinOptions.AddOptions
            add.builtinOptions = schema.AddOptionsT()
            ops += [tconv, add]
            n += 1
        sg.operators = ops
    fbu.write_model(model, dst)
    return n


def _ancestors(graph, outputs) -> set[int]:
    """Indices of the nodes that ``outputs`` depend on."""
    producer = {t: i for i, node in enumerate(graph.node) for t in node.output}
    seen: set[int] = set()
    stack = list(outputs)
    while stack:
        i = producer.get(stack.pop())
        if i is None or i in seen:
            continue
        seen.add(i)
        stack.extend(graph.node[i].input)
    return seen


def _extract(model, inputs: list[str], outputs: list[str], path: str) -> None:
    import onnx
    from onnx import utils as onnx_utils

    sub = onnx_utils.Extractor(model).extract_model(inputs, outputs)
    sub.producer_name, sub.producer_version = model.producer_name, model.producer_version
    onnx.checker.check_model(sub)
    onnx.save(sub, path)


def _prune_outputs(path: str, keep: tuple[str, ...], split: tuple[str, tuple[str, ...]] | None = None,
                   split_path: str | None = None) -> list[str]:
    """Keep only the ``keep`` outputs; with ``split``, write the subgraph only ``split[1]``
    needs to ``split_path`` and add the tensors it reads to the kept model's outputs (returned)."""
    import onnx

    m = onnx.load(path)
    names = [o.name for o in m.graph.output]
    missing = (set(keep) | set(split[1] if split else ())) - set(names)
    if missing:
        raise SystemExit(f"{path}: outputs {sorted(missing)} not found in {names}")
    ins = [i.name for i in m.graph.input]
    cut: list[str] = []
    if split is not None:
        trunk = _ancestors(m.graph, keep)
        head = _ancestors(m.graph, split[1]) - trunk
        made = {t for i in trunk for t in m.graph.node[i].output} | set(ins)
        cut = sorted({t for i in head for t in m.graph.node[i].input if t in made})
        _extract(m, cut, list(split[1]), split_path)
    _extract(m, ins, [o for o in names if o in keep] + cut, path)
    return cut


def _store_float16(path: str) -> int:
    """Store each float32 weight that float16 holds exactly as float16 + a ``Cast`` (lossless).

    The mediapipe weights are float16 to begin with, so this halves the file without changing a
    single value; onnxruntime folds the casts when it loads the model. Returns the count.
    """
    import onnx
    from onnx import helper, numpy_helper

    m = onnx.load(path)
    g = m.graph
    casts, n = [], 0
    for init in g.initializer:
        if init.data_type != onnx.TensorProto.FLOAT:
            continue
        a = numpy_helper.to_array(init)
        if a.size < 16:
            continue
        h = a.astype(np.float16)
        if not np.array_equal(h.astype(np.float32), a):
            continue
        name = init.name
        init.CopyFrom(numpy_helper.from_array(h, name + "__fp16"))
        casts.append(helper.make_node("Cast", [name + "__fp16"], [name], to=onnx.TensorProto.FLOAT,
                                      name=name + "__cast"))
        n += 1
    nodes = casts + list(g.node)
    del g.node[:]
    g.node.extend(nodes)
    onnx.checker.check_model(m)
    onnx.save(m, path)
    return n


def max_abs_diff(tflite_path: str, onnx_path: str, seed: int = 0, split_path: str | None = None,
                 logits: tuple[str, ...] = ()) -> dict[str, float]:
    """Largest |onnx - tflite| per output, on one uniform random input in the model's range.

    With ``split_path`` the split-off model runs on the first model's extra outputs, and its
    outputs are compared too. Outputs named in ``logits`` are compared as probabilities
    (sigmoid): the segmentation logits reach +-1400 on noise, where float32 rounding alone
    differs by more than 0.1.
    """
    import onnxruntime as ort

    rng = np.random.default_rng(seed)
    it = _interpreter(model_path=tflite_path)
    it.allocate_tensors()
    d_in = it.get_input_details()[0]
    x = rng.uniform(0.0, 1.0, d_in["shape"]).astype(np.float32)
    it.set_tensor(d_in["index"], x)
    it.invoke()
    ref = {d["name"]: it.get_tensor(d["index"]) for d in it.get_output_details()}
    sess = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    got = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {sess.get_inputs()[0].name: x})))
    if split_path:
        head = ort.InferenceSession(split_path, providers=["CPUExecutionProvider"])
        feeds = {i.name: got[i.name] for i in head.get_inputs()}
        got.update(zip([o.name for o in head.get_outputs()], head.run(None, feeds)))
    def prob(a):
        return 1.0 / (1.0 + np.exp(-np.clip(a, -80, 80)))

    return {k: float(np.abs((prob(v) - prob(ref[k])) if k in logits else (v - ref[k])).max())
            for k, v in got.items() if k in ref}


def convert(tflite_path: str, onnx_path: str, keep: tuple[str, ...] | None, work: str,
            split: tuple[str, tuple[str, ...]] | None = None) -> dict[str, float]:
    """Densify, convert with tf2onnx, prune (and split) and check one model; returns the parity figures."""
    dense = os.path.join(work, Path(tflite_path).stem + "_dense.tflite")
    n = densify_tflite(tflite_path, dense)
    print(f"{Path(tflite_path).name}: {n} DENSIFY ops replaced by dense weights")
    n = rewrite_transpose_conv_bias(dense, dense)
    if n:
        print(f"{Path(tflite_path).name}: {n} Convolution2DTransposeBias ops -> TRANSPOSE_CONV + ADD")
    tmp = onnx_path + ".tmp.onnx"
    # opset 13 everywhere, except where tf2onnx emits HardSwish (an opset-14 op)
    opset = "14" if "selfie" in Path(tflite_path).name else "13"
    subprocess.run([sys.executable, "-m", "tf2onnx.convert", "--tflite", dense, "--output", tmp,
                    "--opset", opset], check=True)
    split_path = None
    if split is not None:
        split_path = os.path.join(os.path.dirname(onnx_path), split[0])
    if keep is not None:
        _prune_outputs(tmp, keep, split, split_path and split_path + ".tmp.onnx")
    for path, final in ((tmp, onnx_path), (split_path and split_path + ".tmp.onnx", split_path)):
        if path:
            print(f"{Path(final).name}: {_store_float16(path)} weights stored as float16 (exactly)")
            os.replace(path, final)
    # parity against the original tflite file (the custom-op rewrite is checked against it
    # where the interpreter can run it; selfie_segmentation's custom op it cannot: the
    # rewritten file is the reference there)
    ref = tflite_path if _runs(tflite_path) else dense
    diff = max_abs_diff(ref, onnx_path, split_path=split_path, logits=split[1] if split else ())
    print(f"{Path(onnx_path).name}: max |onnx - tflite| per output: {diff}")
    return diff


def _runs(tflite_path: str) -> bool:
    try:
        _interpreter(model_path=tflite_path).allocate_tensors()
        return True
    except RuntimeError:
        return False


def _sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _fetch_wheel(work: str) -> str:
    dest = os.path.join(work, "wheel")
    found = glob.glob(os.path.join(dest, f"mediapipe-{MEDIAPIPE_VERSION}-*.whl"))
    if found:
        return found[0]
    subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", f"mediapipe=={MEDIAPIPE_VERSION}",
                    "--python-version", "311", "--platform", "manylinux_2_28_x86_64",
                    "--only-binary=:all:", "-d", dest], check=True)
    return glob.glob(os.path.join(dest, f"mediapipe-{MEDIAPIPE_VERSION}-*.whl"))[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="detectors/models", help="output folder for the .onnx files")
    ap.add_argument("--wheel", help="a downloaded mediapipe-0.10.21 wheel (default: pip download it)")
    ap.add_argument("--work", default="/tmp/bp", help="scratch folder (wheel, unpacked tflite files)")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    os.makedirs(args.work, exist_ok=True)
    wheel = args.wheel or _fetch_wheel(args.work)
    unpack = os.path.join(args.work, "ex")
    with zipfile.ZipFile(wheel) as z:
        names = [spec[0] for spec in MODELS.values()]
        lic = [n for n in z.namelist() if n.endswith(".dist-info/LICENSE")]
        z.extractall(unpack, members=names + lic)
    lines = [
        "The ONNX models in this folder are converted from Google's mediapipe, Apache License 2.0",
        "(the licence text is LICENSE.mediapipe, copied from the wheel's dist-info/LICENSE).",
        "Copyright 2019-2025 The MediaPipe Authors.",
        "",
        f"Source: the PyPI wheel {Path(wheel).name}",
        f"        sha256 {_sha256(wheel)}",
        "Converted by detectors/convert_mediapipe.py (tensorflow-cpu 2.15.1, tf2onnx 1.16.1, opset 13;",
        "selfie_segmentation: opset 14, for HardSwish):",
        "sparse (DENSIFY) weights rewritten as dense constants; mediapipe's custom",
        "Convolution2DTransposeBias op (selfie_segmentation) rewritten as the builtin TRANSPOSE_CONV",
        "followed by ADD of its bias; tflite -> ONNX with tf2onnx; pose_landmark_full's segmentation",
        "head split into pose_landmark_segmentation.onnx, which reads two intermediate tensors that",
        "pose_landmark_full.onnx outputs besides its own (so the mask is computed only when asked",
        "for); weights stored as float16 where float16 holds them exactly (they are float16 in the",
        "tflite files), cast to float32 at run time. The network weights are unchanged.",
        "pose_landmark_lite/heavy are not in the wheel (mediapipe downloads them at run time), so",
        "only the 'full' landmark model is bundled.",
        "smplify/keypoints/face468.py holds the face mesh's contour index pairs, taken from the",
        "wheel's mediapipe/python/solutions/face_mesh_connections.py (Apache-2.0, as above).",
        "",
    ]
    work = os.path.join(args.work, "convert")  # a fixed path: tf2onnx writes it into the model
    os.makedirs(work, exist_ok=True)
    for onnx_name, (inner, keep, split) in MODELS.items():
        src = os.path.join(unpack, inner)
        dst = os.path.join(args.out, onnx_name)
        diff = convert(src, dst, keep, work, split)
        lines += [f"{onnx_name}  <-  {inner}",
                  f"    tflite sha256 {_sha256(src)}",
                  f"    onnx   sha256 {_sha256(dst)}"]
        if split is not None:
            lines += [f"    {split[0]} (its {', '.join(split[1])} output) sha256 "
                      f"{_sha256(os.path.join(args.out, split[0]))}"]
        lines += [f"    max |onnx - tflite| on a random input: {max(diff.values()):.2e}"
                  + (" (segmentation as probabilities)" if split is not None else "")]
    if lic:
        Path(args.out, "LICENSE.mediapipe").write_bytes(Path(unpack, lic[0]).read_bytes())
    Path(args.out, "NOTICE").write_text("\n".join(lines) + "\n")
    print(f"wrote {len(MODELS)} models, LICENSE.mediapipe and NOTICE to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
