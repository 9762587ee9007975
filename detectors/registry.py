"""Find and build detectors by name: built-ins, file readers, ONNX files and entry points.

A detector *spec* is one of:

- ``"blazepose"`` (the default): the bundled BlazePose ONNX models;
- ``"onnx:/path/model.onnx"``: a top-down (RTMPose SimCC, ViTPose/HRNet heatmap) or bottom-up
  (YOLO-pose) ONNX model, see :mod:`smplify.detectors.onnx_model`;
- ``"openpose:/path/file_or_dir"``, ``"coco:/path/ann.json"``, ``"mmpose:/path/preds.json"``,
  ``"mpii:/path/ann.json"``: annotation / prediction readers;
- ``"csv:/path.csv"``, ``"npy:/path.npy"`` (or a folder of them): plain ``x, y, conf`` arrays,
  which need ``layout``;
- a bare existing path: the kind is taken from its extension (``.onnx``, ``.csv``, ``.npy``; a
  ``.json`` file is recognised by its content);
- the name of a third-party detector registered in the ``"smplify.detectors"`` entry-point
  group, e.g. in the plug-in's ``pyproject.toml``::

      [project.entry-points."smplify.detectors"]
      mydet = "mypackage.mymodule:MyDetector"

  The object is called with the options (and ``layout=`` when given and accepted) and must
  return something with ``name``, ``layout`` and ``detect(image, *, image_path=None)``.

Nothing is imported until a detector is created, so listing never loads a network.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

from smplify.errors import ConfigError, InputFileError

__all__ = ["available_detectors", "create_detector", "BUILTIN_DETECTORS", "FILE_SCHEMES",
           "ENTRY_POINT_GROUP", "DEFAULT_DETECTOR"]

ENTRY_POINT_GROUP = "smplify.detectors"
DEFAULT_DETECTOR = "blazepose"

# name -> (import path "module:attr", one-line description)
BUILTIN_DETECTORS: dict[str, tuple[str, str]] = {
    "blazepose": ("smplify.detectors.blazepose:BlazePoseDetector",
                  "bundled BlazePose (MediaPipe, Apache-2.0) on onnxruntime: 33 keypoints, several people"),
}

# scheme -> (import path, one-line description, needs a layout)
FILE_SCHEMES: dict[str, tuple[str, str, bool]] = {
    "onnx": ("smplify.detectors.onnx_factory:create_onnx_detector",
             "your ONNX pose model: RTMPose (SimCC), ViTPose/HRNet (heatmaps) or YOLO-pose", False),
    "openpose": ("smplify.detectors.openpose_json:OpenPoseJsonReader",
                 "OpenPose JSON (BODY_25 / COCO-18, hands, face): one <stem>_keypoints.json per image, or a folder",
                 False),
    "coco": ("smplify.detectors.coco_json:CocoJsonReader",
             "COCO keypoints JSON (17 points, or COCO-WholeBody 133), matched to images by file_name", False),
    "mmpose": ("smplify.detectors.mmpose_json:MMPoseJsonReader",
               "MMPose prediction JSON (instances with keypoints + keypoint_scores), file or folder", False),
    "mpii": ("smplify.detectors.mpii_json:MpiiJsonReader",
             "MPII-style JSON list (image, joints, joints_vis), 16 joints", False),
    "csv": ("smplify.detectors.array_keypoints:ArrayKeypointsReader",
            "CSV rows of x, y, conf per keypoint (K or P*K rows); needs --detector-layout", True),
    "npy": ("smplify.detectors.array_keypoints:ArrayKeypointsReader",
            "NPY array (K, 3) or (P, K, 3) of x, y, conf; needs --detector-layout", True),
}


def _entry_points() -> list[importlib.metadata.EntryPoint]:
    try:
        return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
    except Exception:  # a broken installed distribution must not break the CLI
        return []


def available_detectors() -> dict[str, str]:
    """Every detector spec this installation understands, with a one-line description.

    Keys are built-in names (``"blazepose"``), file schemes written as ``"onnx:PATH"`` etc., and
    the names of third-party detectors from the ``"smplify.detectors"`` entry-point group.
    Nothing is imported to build the list.
    """
    out = {}
    for name, (import_path, desc) in BUILTIN_DETECTORS.items():
        try:
            present = importlib.util.find_spec(import_path.partition(":")[0]) is not None
        except (ImportError, ValueError):
            present = False
        out[name] = desc if present else f"{desc} [not installed in this build]"
    for scheme, (_, desc, _) in FILE_SCHEMES.items():
        out[f"{scheme}:PATH"] = desc
    for ep in _entry_points():
        if ep.name in out:
            continue  # built-ins win; a plug-in cannot shadow them
        dist = getattr(getattr(ep, "dist", None), "name", None)
        out[ep.name] = f"third-party detector {ep.value}" + (f" (from {dist})" if dist else "")
    return out


def _load(import_path: str, what: str) -> Callable[..., Any]:
    module, _, attr = import_path.partition(":")
    try:
        obj = importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name and module.startswith(e.name):
            raise ConfigError(f"the {what} detector is not available in this installation "
                              f"(module {module} is missing); run `smplify detectors` for the others") from None
        raise
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def _call(factory: Callable[..., Any], what: str, args: tuple, options: dict[str, Any]):
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        sig = None
    if sig is not None:
        try:
            sig.bind(*args, **options)
        except TypeError as e:
            accepted = [p for p in sig.parameters if p not in ("self", "args", "kwargs")]
            raise ConfigError(f"detector {what!r}: {e}; it accepts {', '.join(accepted) or 'no options'}") from None
    return factory(*args, **options)


def _accepts(factory: Callable[..., Any], name: str) -> bool:
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return True
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def _sniff_json(path: Path) -> str:
    """Which reader a ``.json`` file needs: ``openpose``, ``coco``, ``mmpose`` or ``mpii``."""
    from smplify.detectors.json_util import load_json

    data = load_json(path)
    if isinstance(data, dict):
        if "people" in data:
            return "openpose"
        if "annotations" in data and "images" in data:
            return "coco"
        if "instance_info" in data or "instances" in data:
            return "mmpose"
    if isinstance(data, list):
        first = data[0] if data and isinstance(data[0], dict) else {}
        if "joints" in first and "image" in first:
            return "mpii"
        return "mmpose"
    raise ConfigError(f"cannot tell which keypoint format {str(path)!r} is; "
                      f"name it, e.g. --detector openpose:{path} (or coco:, mmpose:, mpii:)")


def _scheme_of_path(path: Path) -> str | None:
    ext = path.suffix.lower()
    if ext in (".onnx", ".csv", ".npy"):
        return ext[1:]
    if ext == ".json" and path.is_file():
        return _sniff_json(path)
    if path.is_dir():
        exts = {p.suffix.lower() for p in path.iterdir() if p.is_file()}
        if any(p.name.endswith("_keypoints.json") for p in path.iterdir()):
            return "openpose"
        for e in (".csv", ".npy"):
            if e in exts:
                return e[1:]
    return None


def create_detector(spec: str = DEFAULT_DETECTOR, *, layout: str | None = None, **options: Any):
    """Build a detector from a spec (see the module docstring).

    Args:
        spec: ``"blazepose"``, ``"SCHEME:PATH"``, a bare path, or an entry-point name.
        layout: the keypoint layout of the source (required for CSV/NPY; overrides ONNX model
            metadata; for named detectors only accepted when it is their own layout).
        **options: passed to the detector's constructor (e.g. ``input_size=(192, 256)`` for
            ONNX models, ``hands=True`` for BlazePose); unknown names raise :class:`ConfigError`.
    Raises:
        ConfigError: unknown spec or option, or a missing layout.
        InputFileError: the path in the spec does not exist.
    """
    spec = (spec or DEFAULT_DETECTOR).strip()
    scheme, sep, rest = spec.partition(":")
    scheme_l = scheme.lower()
    if sep and scheme_l in FILE_SCHEMES and not (len(scheme) == 1 and rest.startswith(("\\", "/"))):
        return _create_from_file(scheme_l, rest, layout, options)
    if spec in BUILTIN_DETECTORS or spec.lower() in BUILTIN_DETECTORS:
        name = spec.lower()
        return _create_named(name, _load(BUILTIN_DETECTORS[name][0], name), layout, options)
    for ep in _entry_points():
        if ep.name == spec:
            try:
                factory = ep.load()
            except Exception as e:
                raise ConfigError(f"third-party detector {spec!r} ({ep.value}) failed to load: {e}") from None
            return _create_named(spec, factory, layout, options)
    path = Path(spec).expanduser()
    if path.exists():
        found = _scheme_of_path(path)
        if found is not None:
            return _create_from_file(found, str(path), layout, options)
        raise ConfigError(f"cannot tell what kind of detector {spec!r} is; prefix it with one of "
                          f"{', '.join(s + ':' for s in FILE_SCHEMES)}")
    if sep and scheme_l not in FILE_SCHEMES and len(scheme) > 1:
        raise ConfigError(f"unknown detector scheme {scheme!r} in {spec!r}; choose one of "
                          f"{', '.join(s + ':PATH' for s in FILE_SCHEMES)} (see `smplify detectors`)")
    raise ConfigError(f"unknown detector {spec!r}; choose one of: {', '.join(available_detectors())} "
                      f"(see `smplify detectors`)")


def _create_named(name: str, factory: Callable[..., Any], layout: str | None, options: dict[str, Any]):
    if layout is not None and _accepts(factory, "layout"):
        options = {**options, "layout": layout}
        layout = None
    det = _call(factory, name, (), options)
    if layout is not None:
        from smplify.keypoints import get_layout

        if get_layout(layout).name != get_layout(det.layout).name:
            raise ConfigError(f"detector {name!r} produces layout {det.layout!r}; "
                              f"--detector-layout {layout!r} does not apply to it (leave it out)")
    return det


def _create_from_file(scheme: str, path_s: str, layout: str | None, options: dict[str, Any]):
    import_path, _, needs_layout = FILE_SCHEMES[scheme]
    if not path_s:
        raise ConfigError(f"detector spec '{scheme}:' needs a path, e.g. {scheme}:/path/to/file")
    path = Path(path_s).expanduser()
    if not path.exists():
        raise InputFileError(f"{scheme} detector file {str(path)!r} does not exist; check the path")
    if needs_layout and layout is None:
        raise ConfigError(f"{scheme} keypoints {str(path)!r} need a layout name, e.g. "
                          f"--detector-layout coco17 (see smplify.keypoints.layout_names())")
    factory = _load(import_path, scheme)
    if scheme in ("csv", "npy"):
        options = {**options, "kind": scheme}
    if layout is not None:
        options = {**options, "layout": layout}
    return _call(factory, f"{scheme}:{path}", (path,), options)

