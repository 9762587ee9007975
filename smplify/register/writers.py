"""Write a registration's files into an output folder, each atomically.

- ``result.json``: the versioned result (:mod:`smplify.register.result`);
- ``fit.ply``: the body fit; ``fit_detail.ply``: the body with its SMPL+D offsets (with detail);
  both in the *input scan's* coordinates and units (``input_from_registration``), so they open
  on top of the scan in any mesh viewer; with a coloured scan the fit carries its colours;
- ``offsets.npz`` (with detail): ``offsets`` ``(V, 3)`` rest-pose offsets (metres, model
  frame), ``rest_vertices`` ``(V, 3)`` the rest mesh of the fitted shape, ``faces``, and the
  body ``params``: re-pose the detailed body with ``body(..., rest_offsets=offsets)``;
- ``residuals.npz``: ``scan_to_fit_mm`` ``(N,)`` per scan point, ``fit_to_scan_mm`` ``(V,)``
  per fit vertex (and ``scan_to_fit_detail_mm``);
- ``report.png``: :func:`smplify.register.report.report_picture`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smplify.io.atomic import atomic_save_npz, atomic_write_bytes, atomic_write_text, ensure_output_dir
from smplify.register.result import RegistrationResult
from smplify.register.scan import Scan

__all__ = ["write_colored_ply", "write_registration"]


def write_colored_ply(path: Path, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None,
                      default=(0.35, 0.55, 0.95)) -> Path:
    """Binary PLY with normals and per-vertex colours (RGB in [0, 1]; ``None``: one colour)."""
    from smplify.io.ply_bytes import ply_bytes
    from smplify.render.scene import vertex_normals

    c = np.tile(np.asarray(default), (len(vertices), 1)) if colors is None else np.asarray(colors)
    rgba = np.concatenate([np.round(255 * np.clip(c, 0, 1)), np.full((len(c), 1), 255)], 1).astype(np.uint8)
    return atomic_write_bytes(path, ply_bytes(vertices, faces, vertex_normals(vertices, faces), rgba))


def write_registration(out_dir, result: RegistrationResult, scan: Scan, faces: np.ndarray, *,
                       rest_vertices: np.ndarray | None = None, colors: np.ndarray | None = None,
                       report: bool = True) -> dict:
    """Write every file of ``result`` into ``out_dir``; returns ``{kind: file name}``
    (also stored in ``result.outputs``)."""
    out = ensure_output_dir(out_dir)
    names = {"fit": "fit.ply"}
    write_colored_ply(out / "fit.ply", scan.to_input(result.vertices), faces, colors)
    res = {f"{k}_mm": v for k, v in (result.residuals or {}).items()}
    if result.detail_vertices is not None:
        names["fit_detail"] = "fit_detail.ply"
        write_colored_ply(out / "fit_detail.ply", scan.to_input(result.detail_vertices), faces, colors)
        names["offsets"] = "offsets.npz"
        atomic_save_npz(out / "offsets.npz", {
            "offsets": result.offsets.astype(np.float32), "faces": faces.astype(np.int32),
            "rest_vertices": (rest_vertices if rest_vertices is not None else np.zeros((0, 3))).astype(np.float32),
            **{k: np.asarray(v, np.float32) for k, v in result.params.items()}})
    if res:
        names["residuals"] = "residuals.npz"
        atomic_save_npz(out / "residuals.npz", res)
    if report:
        from smplify.register.report import report_picture

        m = result.metrics
        title = (f"{Path(result.source).name}: scan-to-fit {m['scan_to_fit']['mean']} mm"
                 + (f", with detail {m['scan_to_fit_detail']['mean']} mm" if "scan_to_fit_detail" in m else "")
                 + f"; landmarks {'off' if result.landmarks is None else result.landmarks['source']}")
        from smplify.register.metrics import fit_to_scan_mm

        verts = result.detail_vertices if result.detail_vertices is not None else result.vertices
        f2s = fit_to_scan_mm(verts, scan.points)
        f2s[f2s > 50.0] = np.nan   # no scan data there (a hole, the far side of a depth scan)
        img = report_picture(scan, verts, faces, f2s, np.asarray(result.facing), title)
        from smplify.io.outputs import write_png

        write_png(out / "report.png", img)  # encoded in memory, written atomically (a full disk: one error)
        names["report"] = "report.png"
    names["result"] = "result.json"
    result.outputs = dict(names)
    atomic_write_text(out / "result.json", result.to_json())
    return names
