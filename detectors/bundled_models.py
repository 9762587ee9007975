"""The ONNX models bundled in ``smplify.detectors`` (``models/``): paths and cached sessions."""

from __future__ import annotations

import threading
from importlib import resources
from pathlib import Path

from smplify.errors import ModelFileError

__all__ = ["bundled_model_path", "load_bundled_model", "REGENERATE_HINT"]

REGENERATE_HINT = (
    "reinstall smplify, or regenerate the models from a source checkout with "
    "`python detectors/convert_mediapipe.py --out detectors/models` (it needs tensorflow-cpu and "
    "tf2onnx in a separate venv; see that script's docstring)"
)

_SESSIONS: dict[tuple[str, int], object] = {}
_LOCK = threading.Lock()


def bundled_model_path(name: str) -> Path:
    """Path of a bundled model file, e.g. ``"pose_detection.onnx"``; raises :class:`ModelFileError`."""
    try:
        path = Path(str(resources.files("smplify.detectors").joinpath("models", name)))
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - broken install
        path = Path(__file__).resolve().parent / "models" / name
    if not path.is_file():
        raise ModelFileError(f"bundled detector model {path} is missing; {REGENERATE_HINT}")
    return path


def load_bundled_model(name: str, num_threads: int = 0):
    """An ``onnxruntime.InferenceSession`` of a bundled model, created once per process.

    ``num_threads`` is onnxruntime's intra-op thread count (0 = its default).
    """
    key = (name, int(num_threads))
    with _LOCK:
        sess = _SESSIONS.get(key)
        if sess is not None:
            return sess
        import onnxruntime as ort

        path = bundled_model_path(name)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = int(num_threads)
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            sess = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own untyped errors for corrupt files
            raise ModelFileError(f"bundled detector model {path} cannot be loaded ({exc}); "
                                 f"{REGENERATE_HINT}") from exc
        _SESSIONS[key] = sess
        return sess
