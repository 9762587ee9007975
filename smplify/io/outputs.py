"""`write_fit_outputs`: every file of one fitted image, result.json first.

Order: ``result.json``, ``result.npz``, ``person_<i>.<obj|ply|glb>``, the appearance files
(``--texture`` / ``--vertex-colors``, :mod:`smplify.io.appearance_outputs`), then the pictures
``overlay.png``, ``side.png``, ``keypoints.png`` and ``report.png``. The pictures come last, so a
renderer that fails (no GL, out of memory, ...) never costs the numbers: everything else is
written, then a :class:`~smplify.errors.RenderError` says what failed and what was kept.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from smplify.errors import OutputError, RenderError
from smplify.fitting.result import FitResult
from smplify.util.atomic import atomic_write_bytes, ensure_output_dir
from smplify.io.mesh_files import write_person_meshes
from smplify.io.options import OutputOptions
from smplify.io.result_files import RESULT_JSON, RESULT_NPZ, result_vertices, write_result_json, write_result_npz

__all__ = ["write_fit_outputs", "write_png", "render_result_views"]


def write_png(path: str | os.PathLike, image_bgr: np.ndarray) -> Path:
    """Encode ``image_bgr`` ((H, W, 3) uint8 BGR) as PNG and write it atomically."""
    ok, buf = cv2.imencode(".png", image_bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise OutputError(f"cannot encode {str(path)!r} as PNG")
    return atomic_write_bytes(path, buf.tobytes())


def _canvas(result: FitResult, image_bgr: np.ndarray | None) -> np.ndarray:
    if image_bgr is not None:
        return image_bgr
    return np.full((result.camera.height, result.camera.width, 3), 96, np.uint8)


def render_result_views(result: FitResult, image_bgr: np.ndarray | None, vertices, faces,
                        options: OutputOptions, renderer=None) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Draw ``options.views`` for a result.

    Args:
        result: the fit.
        image_bgr: the image (``None``: a grey canvas of the camera's size).
        vertices: per fitted person ``(V, 3)`` camera-space vertices.
        faces: ``(F, 3)``.
        options: which views, colours, alpha, scale, renderer.
        renderer: a renderer to reuse, or ``None`` for ``get_renderer(options.renderer)``.
    Returns:
        ``({view: BGR image}, {view: why it failed})``; each view fails alone.
    """
    from smplify.render.scene import group_up
    from smplify.render.views import (body_up_vectors, draw_keypoints, make_report, person_meshes,
                                      render_overlay, render_side, report_caption)

    img = _canvas(result, image_bgr)
    ok_idx = [i for i, p in enumerate(result.people) if p.ok]
    ok = [result.people[i] for i in ok_idx]
    want = set(options.views)
    need = {v for v in ("overlay", "side", "keypoints") if v in want or "report" in want}
    pics: dict[str, np.ndarray] = {}
    errors: dict[str, str] = {}
    meshes = person_meshes(ok, vertices, faces, options, indices=ok_idx) if ok else []
    r = None
    if meshes and need & {"overlay", "side"}:
        try:
            from smplify.render.renderer import get_renderer

            r = renderer or get_renderer(options.renderer)
        except Exception as e:  # noqa: BLE001 - reported as a RenderError by the caller
            errors["renderer"] = f"{type(e).__name__}: {e}"
    jobs = {
        "overlay": lambda: render_overlay(img, meshes, result.camera, options, renderer=r),
        "side": lambda: render_side(meshes, result.camera, options, up=group_up(body_up_vectors(ok)), renderer=r),
        "keypoints": lambda: draw_keypoints(img, result.people, result.camera, options),
    }
    for name in ("overlay", "side", "keypoints"):
        if name not in need:
            continue
        if name != "keypoints" and meshes and r is None:
            errors[name] = errors.get("renderer", "no renderer")
            continue
        try:
            pics[name] = jobs[name]()
        except Exception as e:  # noqa: BLE001 - one failed view must not cost the others
            errors[name] = f"{type(e).__name__}: {e}"
    if "report" in want:
        panels = [pics[v] for v in ("overlay", "side", "keypoints") if v in pics]
        if panels:
            name = Path(result.image_path).name if result.image_path else None
            try:
                pics["report"] = make_report(panels, report_caption(name, result.people, result.frame_index))
            except Exception as e:  # noqa: BLE001
                errors["report"] = f"{type(e).__name__}: {e}"
        else:
            errors.setdefault("report", "no panel could be drawn")
    return {k: v for k, v in pics.items() if k in want}, errors


def _appearance_files(result, image_bgr, vertices, faces, out, body, opts, renderer, paths) -> Exception | None:
    """Add the appearance files (:mod:`smplify.io.appearance_outputs`) to ``paths``; an error comes
    back to be raised once the pictures are written too."""
    if not opts.appearance.wanted:
        return None  # before the import: appearance's modules cost a process ~0.3 s to load
    from smplify.errors import ConfigError, SmplifyError
    from smplify.io.appearance_outputs import write_appearance_outputs

    if image_bgr is None:
        return ConfigError("--texture / --vertex-colors colour the bodies from the image, and there is none "
                           "here: give the image with the keypoints, or leave those flags out")
    try:
        paths.update(write_appearance_outputs(result, image_bgr, vertices, faces, out, body=body,
                                              appearance=opts.appearance, options=opts, renderer=renderer))
    except SmplifyError as e:
        e.paths = paths  # type: ignore[attr-defined]
        return e
    return None


def write_fit_outputs(result: FitResult, image_bgr: np.ndarray | None, out_dir: str | os.PathLike, *,
                      body=None, options: OutputOptions | None = None, renderer=None,
                      timings: dict | None = None) -> dict[str, Path]:
    """Write all files of one fitted image into ``out_dir``; ``result.json`` first.

    Args:
        result: the fit.
        image_bgr: the image it was fitted on (``(H, W, 3)`` uint8 BGR), or ``None`` (the
            pictures then use a grey canvas).
        out_dir: folder (created if needed).
        body: the :class:`~smplify.body.base.BodyModel` that fitted it (default:
            ``load_body_model(result.body_model)``), used to rebuild the meshes.
        options: :class:`OutputOptions` (defaults when ``None``).
        renderer: a renderer to reuse across calls (default: ``get_renderer(options.renderer)``).
        timings: a dict to which the seconds spent are added, under ``"write"`` (result files
            and meshes) and ``"render"`` (drawing and encoding the pictures).
    Returns:
        ``{file name: path}`` of the files written (``"result.json"``, ``"result.npz"``,
        ``"person_0.obj"``, ``"overlay.png"``, ...).

    Raises:
        OutputError: ``out_dir`` cannot be created or written (nothing is written then).
        RenderError: a picture could not be drawn; every other file was written (its ``paths``
            attribute holds them) and the message says which.
    """
    opts = options or OutputOptions()
    clock = timings if timings is not None else {}
    t0 = time.perf_counter()
    out = ensure_output_dir(out_dir)
    paths: dict[str, Path] = {RESULT_JSON: write_result_json(result, out / RESULT_JSON)}
    ok_idx = [i for i, p in enumerate(result.people) if p.ok]
    need_mesh = bool(ok_idx) and (opts.write_npz or opts.mesh_formats or opts.views or opts.appearance.wanted)
    vertices, faces = [], None
    if need_mesh:
        if body is None:
            from smplify.body.registry import load_body_model

            body = load_body_model(result.body_model)
        vertices = result_vertices(result, body)
        faces = body.faces.detach().cpu().numpy() if hasattr(body.faces, "detach") else np.asarray(body.faces)
    if opts.write_npz:
        paths[RESULT_NPZ] = write_result_npz(result, out / RESULT_NPZ, vertices if need_mesh else None, faces)
    if ok_idx and opts.mesh_formats:
        from smplify.render.colors import person_color

        cols = [person_color(result.people[i].track_id if result.people[i].track_id is not None else i, opts.colors)
                for i in ok_idx]
        paths.update(write_person_meshes(out, vertices, faces, ok_idx, opts.mesh_formats, world=opts.world,
                                         colors=cols))
    late = _appearance_files(result, image_bgr, vertices, faces, out, body, opts, renderer, paths) if ok_idx else None
    t1 = time.perf_counter()
    clock["write"] = clock.get("write", 0.0) + t1 - t0
    if not opts.views:
        if late:
            raise late
        return paths
    pics, errors = render_result_views(result, image_bgr, vertices, faces, opts, renderer)
    # PNG encoding releases the GIL: encode the pictures side by side.
    with ThreadPoolExecutor(max_workers=min(4, max(1, len(pics)))) as ex:
        futs = {name: ex.submit(write_png, out / f"{name}.png", pic) for name, pic in pics.items()}
    for name, fut in futs.items():
        paths[f"{name}.png"] = fut.result()
    clock["render"] = clock.get("render", 0.0) + time.perf_counter() - t1
    if errors:
        failed = [v for v in opts.views if v in errors]
        why = "; ".join(f"{v}: {errors[v]}" for v in failed) or "; ".join(errors.values())
        err = RenderError(f"could not draw {', '.join(failed) or 'the pictures'} ({why}); "
                          f"{', '.join(paths)} were written to {str(out)!r}"
                          f"{'' if opts.renderer == 'software' else '; try --renderer software'}")
        err.paths = paths  # type: ignore[attr-defined]
        raise err
    if late:
        raise late
    return paths
