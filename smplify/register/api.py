"""``smplify.register_scan``: fit a body to a 3D scan, point cloud or depth image.

Everything the ``smplify register`` command does, as one call; see :mod:`smplify.register` for
the method and :mod:`smplify.register.result` for what comes back.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import torch

from smplify.register.config import RegisterConfig
from smplify.register.inputs import read_scan
from smplify.register.pipeline import get_landmarks, register_loaded
from smplify.register.result import RegistrationResult
from smplify.register.scan import Scan
from smplify.util.threads import torch_threads

__all__ = ["register_scan"]


def _rest_vertices(body, shape) -> "torch.Tensor":
    z = torch.zeros(1, 3)
    with torch.no_grad():
        return body(torch.zeros(1, body.num_pose_joints, 3), torch.as_tensor(shape)[None], z, z,
                    vertices=True).vertices[0].numpy()


def register_scan(scan: str | os.PathLike | Scan, *, out: str | os.PathLike | None = None,
                  config: RegisterConfig | None = None, units: str | None = None, up: str | None = None,
                  intrinsics=None, depth_unit: float | None = None, landmarks: str | None = None,
                  detail: str | None = None, body: str | None = None, report: bool = True) -> RegistrationResult:
    """Register a body model to one scan.

    Args:
        scan: a scan file (PLY, OBJ, GLB, OFF, STL, XYZ, PTS, NPY; a depth PNG16 / EXR / NPY with
            ``intrinsics``), or a :class:`~smplify.register.scan.Scan`.
        out: output folder for ``result.json``, the meshes, ``offsets.npz``, ``residuals.npz``
            and ``report.png`` (:mod:`smplify.register.writers`); ``None`` writes nothing.
        config: the settings (:class:`~smplify.register.config.RegisterConfig`); ``landmarks``,
            ``detail`` and ``body`` override its fields of the same name.
        units: ``"m"``, ``"cm"``, ``"mm"`` or ``None`` (detected). up: ``"+y"``, ``"-z"``, ... or
            ``None`` (estimated). intrinsics: ``"fx,fy,cx,cy"`` or a Camera, for depth images.
        depth_unit: metres per stored depth unit (default: mm for integer images, m for float).
        report: write ``report.png`` (needs ``out``).
    Returns:
        the :class:`~smplify.register.result.RegistrationResult` (its ``vertices``,
        ``detail_vertices``, ``offsets`` and ``residuals`` filled).
    Raises:
        SmplifyError subclasses: a bad file or setting (one line naming the file and the fix),
        :class:`~smplify.register.errors.NotAPersonError` when no body explains the scan.
    """
    from smplify.body import load_body_model

    cfg = config or RegisterConfig()
    over = {k: v for k, v in (("landmarks", landmarks), ("detail", detail), ("body", body)) if v is not None}
    if over:
        cfg = dataclasses.replace(cfg, **over)
    t0 = time.perf_counter()
    timings: dict = {}
    if not isinstance(scan, Scan):
        scan = read_scan(Path(scan), units=units, up=up, intrinsics=intrinsics, depth_unit=depth_unit)
    warnings = list(scan.warnings)
    timings["read"] = time.perf_counter() - t0
    with torch_threads(cfg.threads):
        model = load_body_model(cfg.body)
        t = time.perf_counter()
        lm = get_landmarks(scan, cfg.landmarks, warnings)
        timings["landmarks"] = time.perf_counter() - t
        result = register_loaded(model, scan, cfg, lm, timings, warnings)
        timings["total"] = time.perf_counter() - t0
        result.timings = {k: round(v, 3) for k, v in timings.items()}
        if out is not None:
            from smplify.register.colors import transfer_colors
            from smplify.register.writers import write_registration

            colors = None
            if scan.colors is not None:
                colors, _ = transfer_colors(result.vertices, scan.points, scan.colors)
            write_registration(out, result, scan, model.faces.numpy(), colors=colors, report=report,
                               rest_vertices=_rest_vertices(model, result.params["shape"])
                               if result.offsets is not None else None)
    return result
