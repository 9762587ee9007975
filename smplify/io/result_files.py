"""``result.json`` and ``result.npz``: writing them atomically, reading them back, rebuilding meshes.

``result.json`` is :meth:`FitResult.to_dict`, described by the JSON Schema
``smplify/io/result.schema.json`` (:func:`result_schema`; the order of its people, the meaning
of its ``timings``): OpenCV
camera coordinates (x right, y down, z forward, metres), pixels, axis-angle radians; floats
rounded to 1e-6. ``result.npz`` holds the same fitted people as float32 arrays, unrounded, plus
the mesh (numpy, no pickles), for the ``P`` fitted people (``ok``) in ``result.people`` order:

========================  ==================  ==============================================
key                       shape               meaning
========================  ==================  ==============================================
``person_index``          ``(P,)`` int32      index of each fitted person in ``people``
``track_id``              ``(P,)`` int32      identity across frames, -1 = none
``pose``                  ``(P, J-1, 3)``     axis-angle per non-root joint, radians
``shape``                 ``(P, S)``          shape parameters
``global_orient``         ``(P, 3)``          axis-angle, model frame -> camera, radians
``transl``                ``(P, 3)``          metres
``face_units``            ``(P, E)``          face-unit weights (bodies with face units only)
``keypoints3d``           ``(P, K, 3)``       input-layout keypoints, camera space, metres
``keypoints3d_valid``     ``(P, K)`` bool     which of those the model regresses
``keypoints3d_coco17``    ``(P, 17, 3)``      COCO-17 keypoints, camera space, metres
``keypoints2d_fit``       ``(P, K, 2)``       their reprojection, pixels
``keypoints2d``           ``(N, K, 2)``       input keypoints of all ``N`` people, pixels
``keypoints2d_conf``      ``(N, K)``          their confidences
``vertices``              ``(P, V, 3)``       mesh vertices, camera space, metres (if written)
``faces``                 ``(F, 3)`` int32    triangles (if written)
``K``                     ``(3, 3)``          camera intrinsics; ``image_size`` ``(2,)`` = W, H
``joint_names`` ...       ``(J,)`` str        also ``shape_names``, ``keypoint_names``
========================  ==================  ==============================================
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from smplify.errors import InputFileError, OutputError
from smplify.fitting.result import SCHEMA_VERSION, FitResult
from smplify.util.atomic import atomic_save_npz, atomic_write_text
from smplify.keypoints import get_layout

__all__ = ["write_result_json", "write_result_npz", "result_arrays", "load_result", "result_vertices",
           "result_schema", "RESULT_JSON", "RESULT_NPZ"]

RESULT_JSON = "result.json"
RESULT_NPZ = "result.npz"


def result_schema() -> dict:
    """The JSON Schema of ``result.json`` (``smplify/io/result.schema.json``, shipped with the package)."""
    from importlib.resources import files

    return json.loads(files("smplify.io").joinpath("result.schema.json").read_text(encoding="utf-8"))


def write_result_json(result: FitResult, path: str | os.PathLike) -> Path:
    """Write ``result.to_dict()`` to ``path`` atomically; returns the path.

    Raises:
        OutputError: the folder cannot be written, or the result holds NaN/inf values.
    """
    try:
        text = json.dumps(result.to_dict(), indent=1, allow_nan=False)
    except ValueError as e:
        raise OutputError(f"cannot write {str(path)!r}: the result holds non-finite numbers ({e})") from None
    return atomic_write_text(path, text + "\n")


def result_arrays(result: FitResult, vertices: Sequence[np.ndarray] | None = None,
                  faces: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The ``result.npz`` arrays (see the module docstring) of ``result``."""
    ok = [i for i, p in enumerate(result.people) if p.ok]
    lay = get_layout(result.layout)
    K = len(lay)
    P = len(ok)

    def stack(name, shape, dtype=np.float32):
        if not ok:
            return np.zeros((0, *shape), dtype)
        return np.stack([np.asarray(getattr(result.people[i], name), dtype) for i in ok])

    J1 = len(result.joint_names) - 1 if result.joint_names else 0
    out = {
        "schema_version": np.array(SCHEMA_VERSION, np.int32),
        "person_index": np.array(ok, np.int32).reshape(P),
        "track_id": np.array([-1 if result.people[i].track_id is None else result.people[i].track_id
                              for i in ok], np.int32).reshape(P),
        "pose": stack("pose", (J1, 3)),
        "shape": stack("shape", (len(result.shape_names),)),
        "global_orient": stack("global_orient", (3,)),
        "transl": stack("transl", (3,)),
        "keypoints3d": stack("keypoints3d", (K, 3)),
        "keypoints3d_valid": stack("keypoints3d_valid", (K,), bool),
        "keypoints3d_coco17": stack("keypoints3d_coco17", (17, 3)),
        "keypoints2d_fit": stack("keypoints2d_fit", (K, 2)),
        "keypoints2d": np.array([p.keypoints2d.xy for p in result.people], np.float32).reshape(-1, K, 2),
        "keypoints2d_conf": np.array([p.keypoints2d.conf for p in result.people], np.float32).reshape(-1, K),
        "K": result.camera.K(),
        "image_size": np.array([result.camera.width, result.camera.height], np.int32),
        "joint_names": np.array(result.joint_names, dtype=np.str_),
        "shape_names": np.array(result.shape_names, dtype=np.str_),
        "keypoint_names": np.array(lay.joints, dtype=np.str_),
    }
    faced = [i for i in ok if result.people[i].face_units is not None]
    if faced and len(faced) == len(ok):  # a body with face units (SMPLify-X mode)
        out["face_units"] = stack("face_units", (len(result.people[ok[0]].face_units),))
    if vertices is not None:
        out["vertices"] = (np.stack([np.asarray(v, np.float32) for v in vertices]) if len(vertices)
                           else np.zeros((0, 0, 3), np.float32))
    if faces is not None:
        out["faces"] = np.asarray(faces, np.int32)
    return out


def write_result_npz(result: FitResult, path: str | os.PathLike, vertices: Sequence[np.ndarray] | None = None,
                     faces: np.ndarray | None = None) -> Path:
    """Write :func:`result_arrays` to ``path`` (compressed, atomic); returns the path."""
    return atomic_save_npz(path, result_arrays(result, vertices, faces))


def _paths(path: str | os.PathLike) -> tuple[Path, Path]:
    p = Path(path)
    if p.is_dir():
        return p / RESULT_JSON, p / RESULT_NPZ
    if p.suffix == ".npz":
        return p.with_suffix(".json"), p
    return p, p.with_suffix(".npz")


def load_result(path: str | os.PathLike, *, body=None, vertices: bool = True
                ) -> tuple[FitResult, list[np.ndarray] | None]:
    """Read a result back and rebuild its meshes with the same body model.

    Args:
        path: a ``result.json``, its ``result.npz``, or the folder holding them. When the
            ``.npz`` sits beside the ``.json`` its unrounded float32 parameters are used.
        body: the :class:`~smplify.body.base.BodyModel` to rebuild with (default:
            ``load_body_model(result.body_model)``).
        vertices: rebuild the meshes (``False``: return ``None`` for them, no body model needed).
    Returns:
        ``(result, verts)``: the :class:`FitResult` (its people's ``clothing`` read from the
        ``person_<i>_clothing.npz`` files of ``--clothing``, see
        :func:`smplify.io.clothing_files.read_clothing`) and, per fitted person (``ok``, in
        ``result.people`` order), ``(V, 3)`` float32 camera-space vertices in metres.

    Raises:
        InputFileError: a missing or unreadable file, or one that is not a smplify result.
    """
    jpath, npath = _paths(path)
    if not jpath.exists():
        raise InputFileError(f"result file {str(jpath)!r} does not exist; give a result.json written by "
                             f"smplify (or its folder)")
    try:
        doc = json.loads(jpath.read_text(encoding="utf-8"))
        result = FitResult.from_dict(doc)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise InputFileError(f"cannot read {str(jpath)!r} as a smplify result ({type(e).__name__}: {e}); "
                             f"give a result.json written by smplify") from None
    if npath.exists():
        result = _with_npz_params(result, npath)
    from smplify.io.clothing_files import read_clothing  # person_<i>_clothing.npz beside it (--clothing)

    if not vertices:
        return read_clothing(jpath.parent, result), None
    if body is None:
        from smplify.body.registry import load_body_model

        body = load_body_model(result.body_model)
    return read_clothing(jpath.parent, result, body), result_vertices(result, body)


def _with_npz_params(result: FitResult, npath: Path) -> FitResult:
    try:
        with np.load(npath, allow_pickle=False) as z:
            idx = z["person_index"].tolist()
            arrs = {k: z[k] for k in ("pose", "shape", "global_orient", "transl", "face_units") if k in z}
    except (OSError, KeyError, ValueError) as e:
        raise InputFileError(f"cannot read {str(npath)!r} ({e}); delete it to use result.json alone") from None
    people = list(result.people)
    if sorted(idx) != [i for i, p in enumerate(people) if p.ok]:
        raise InputFileError(f"{str(npath)!r} does not match {str(npath.with_suffix('.json'))!r} "
                             f"(different fitted people); delete one of them")
    for row, i in enumerate(idx):
        people[i] = dataclasses.replace(people[i], **{k: v[row].astype(np.float32) for k, v in arrs.items()})
    return dataclasses.replace(result, people=tuple(people))


def result_vertices(result: FitResult, body, chunk: int = 16) -> list[np.ndarray]:
    """Camera-space mesh vertices of each fitted person, from the parameters and ``body``.

    Args:
        result: the fit (its ``ok`` people are used, in order).
        body: the same :class:`~smplify.body.base.BodyModel` that fitted it.
        chunk: people per forward pass.
    Returns:
        list of ``(V, 3)`` float32 arrays, metres, OpenCV camera coordinates.
    """
    import torch

    ok = [p for p in result.people if p.ok]
    out: list[np.ndarray] = []
    for s in range(0, len(ok), chunk):
        ps = ok[s:s + chunk]
        t = {k: torch.as_tensor(np.stack([np.asarray(v, np.float32) for v in vs]))
             for k, vs in zip(ps[0].params(), zip(*(p.params().values() for p in ps)))}
        extra = {"face_units": t["face_units"]} if "face_units" in t else {}
        with torch.no_grad():
            v = body(t["pose"], t["shape"], t["global_orient"], t["transl"], vertices=True, **extra).vertices
        out.extend(v.detach().cpu().numpy().astype(np.float32))
    return out
