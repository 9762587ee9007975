"""Convert mediapipe 0.10.21's BlazePose (and hand landmark) tflite models to the bundled ONNX files.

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
3. *Prune*: outputs the detector never reads are removed (the landmark model's segmentation
   mask), so onnxruntime does not compute them.
4. *Store float16*: tf2onnx writes the (float16) tflite weights as float32; each weight that
   float16 holds exactly goes back to float16 with a ``Cast`` node (lossless, half the size).
5. *Check*: the ONNX model and the tflite model get the same random input; the largest output
   difference is printed (see also ``tests/detectors/test_blazepose_parity.py``).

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

# onnx name -> (path inside the wheel, tflite output names to keep; None = all)
MODELS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "pose_detection.onnx": ("mediapipe/modules/pose_detection/pose_detection.tflite", None),
    # Identity: 39x5 landmarks, Identity_1: pose flag, Identity_3: 64x64x39 heatmap,
    # Identity_4: world landmarks. Identity_2 (256x256 segmentation) is dropped.
    "pose_landmark_full.onnx": ("mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
                                ("Identity", "Identity_1", "Identity_3", "Identity_4")),
    "hand_landmark_full.onnx": ("mediapipe/modules/hand_landmark/hand_landmark_full.tflite", None),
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


def _prune_outputs(path: str, keep: tuple[str, ...]) -> None:
    import onnx
    from onnx import utils as onnx_utils

    m = onnx.load(path)
    outs = [o.name for o in m.graph.output if o.name in keep]
    missing = set(keep) - set(outs)
    if missing:
        raise SystemExit(f"{path}: outputs {sorted(missing)} not found in {[o.name for o in m.graph.output]}")
    ins = [i.name for i in m.graph.input]
    sub = onnx_utils.Extractor(m).extract_model(ins, outs)
    sub.producer_name, sub.producer_version = m.producer_name, m.producer_version
    onnx.checker.check_model(sub)
    onnx.save(sub, path)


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


def max_abs_diff(tflite_path: str, onnx_path: str, seed: int = 0) -> dict[str, float]:
    """Largest |onnx - tflite| per output, on one uniform random input in the model's range."""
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
    outs = sess.run(None, {sess.get_inputs()[0].name: x})
    return {o.name: float(np.abs(v - ref[o.name]).max()) for o, v in zip(sess.get_outputs(), outs)}


def convert(tflite_path: str, onnx_path: str, keep: tuple[str, ...] | None, work: str) -> dict[str, float]:
    """Densify, convert with tf2onnx, prune and check one model; returns the parity figures."""
    dense = os.path.join(work, Path(tflite_path).stem + "_dense.tflite")
    n = densify_tflite(tflite_path, dense)
    print(f"{Path(tflite_path).name}: {n} DENSIFY ops replaced by dense weights")
    tmp = onnx_path + ".tmp.onnx"
    subprocess.run([sys.executable, "-m", "tf2onnx.convert", "--tflite", dense, "--output", tmp,
                    "--opset", "13"], check=True)
    if keep is not None:
        _prune_outputs(tmp, keep)
    print(f"{Path(onnx_path).name}: {_store_float16(tmp)} weights stored as float16 (exactly)")
    os.replace(tmp, onnx_path)
    diff = max_abs_diff(tflite_path, onnx_path)
    print(f"{Path(onnx_path).name}: max |onnx - tflite| per output: {diff}")
    return diff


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
        names = [p for p, _ in MODELS.values()]
        lic = [n for n in z.namelist() if n.endswith(".dist-info/LICENSE")]
        z.extractall(unpack, members=names + lic)
    lines = [
        "The ONNX models in this folder are converted from Google's mediapipe, Apache License 2.0",
        "(the licence text is LICENSE.mediapipe, copied from the wheel's dist-info/LICENSE).",
        "Copyright 2019-2025 The MediaPipe Authors.",
        "",
        f"Source: the PyPI wheel {Path(wheel).name}",
        f"        sha256 {_sha256(wheel)}",
        "Converted by detectors/convert_mediapipe.py (tensorflow-cpu 2.15.1, tf2onnx 1.16.1, opset 13):",
        "sparse (DENSIFY) weights rewritten as dense constants, tflite -> ONNX with tf2onnx, outputs",
        "the smplify detector does not read removed (pose_landmark_full: the segmentation mask),",
        "weights stored as float16 where float16 holds them exactly (they are float16 in the tflite",
        "files), cast to float32 at run time. The network weights are unchanged.",
        "pose_landmark_lite/heavy are not in the wheel (mediapipe downloads them at run time), so",
        "only the 'full' landmark model is bundled.",
        "",
    ]
    work = os.path.join(args.work, "convert")  # a fixed path: tf2onnx writes it into the model
    os.makedirs(work, exist_ok=True)
    if True:
        for onnx_name, (inner, keep) in MODELS.items():
            src = os.path.join(unpack, inner)
            dst = os.path.join(args.out, onnx_name)
            diff = convert(src, dst, keep, work)
            lines += [f"{onnx_name}  <-  {inner}",
                      f"    tflite sha256 {_sha256(src)}",
                      f"    onnx   sha256 {_sha256(dst)}",
                      f"    max |onnx - tflite| on a random input: {max(diff.values()):.2e}"]
    if lic:
        Path(args.out, "LICENSE.mediapipe").write_bytes(Path(unpack, lic[0]).read_bytes())
    Path(args.out, "NOTICE").write_text("\n".join(lines) + "\n")
    print(f"wrote {len(MODELS)} models, LICENSE.mediapipe and NOTICE to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
