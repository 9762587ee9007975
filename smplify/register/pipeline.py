"""One scan's registration from a read :class:`~smplify.register.scan.Scan` to a
:class:`~smplify.register.result.RegistrationResult`: landmarks, samples, the rigid search, the
staged fit, the person check, SMPL+D detail, the metrics.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from smplify.fitting.terms import build_priors
from smplify.register.config import RegisterConfig
from smplify.register.detail import fit_offsets
from smplify.register.errors import NotAPersonError
from smplify.register.fit import fit_config, posed_vertices
from smplify.register.landmarks import Landmarks, read_landmarks
from smplify.register.metrics import fit_to_scan_mm, scan_to_fit_mm, summary
from smplify.register.result import RegistrationResult
from smplify.register.sampling import sample_scan
from smplify.register.scan import Scan
from smplify.register.scan_problem import frame_rows
from smplify.register.search import model_subset, search

__all__ = ["get_landmarks", "register_loaded", "flip_upside_down", "body_facing"]


def flip_upside_down(scan: Scan) -> None:
    """Turn ``scan`` (in place) 180 degrees about its x axis: its up axis was estimated upside down."""
    F = np.diag([1.0, -1.0, -1.0])
    scan.points = scan.points @ F.T
    if scan.normals is not None:
        scan.normals = scan.normals @ F.T
    if scan.viewpoint is not None:
        scan.viewpoint = F @ scan.viewpoint
    scan.rotation = F @ scan.rotation
    scan.up = scan.up.split(" ")[0] + " (estimated, turned over by the landmarks)"


def get_landmarks(scan: Scan, mode: str, warnings: list) -> Landmarks | None:
    """Landmarks for ``mode`` (``"auto"``, ``"off"`` or a file path); may turn ``scan`` over."""
    if mode == "off":
        return None
    if mode != "auto":
        return read_landmarks(mode, scan)
    from smplify.register.landmarks_auto import detect_landmarks

    lm = detect_landmarks(scan)
    if lm is None:
        warnings.append("automatic landmarks: the detector found no person in the scan's renders; "
                        "registering without landmarks")
        return None
    if lm.upside_down and "given" not in scan.up:
        flip_upside_down(scan)
        F = np.diag([1.0, -1.0, -1.0])
        lm.points = lm.points @ F.T
        warnings.append("the scan's up axis was estimated upside down; the landmarks turned it over")
    return lm


def body_facing(body, joints: np.ndarray) -> np.ndarray:
    """``(3,)`` unit horizontal front of posed ``joints`` ``(J, 3)`` (registration frame, +y up):
    ``(left - right) x up`` of the hips and the shoulders, from the skeleton itself rather than
    the root's rotation (anny's root bone moves few vertices, so a fit may turn it and undo the
    turn in the spine)."""
    n = body.joint_names
    pairs = [("LeftUpLeg", "RightUpLeg"), ("LeftArm", "RightArm")] if "LeftUpLeg" in n else []
    if not pairs:  # SMPL-family names
        pairs = [(a, b) for a, b in (("left_hip", "right_hip"), ("left_shoulder", "right_shoulder"))
                 if a in n and b in n]
    left = sum(joints[n.index(a)] - joints[n.index(b)] for a, b in pairs) if pairs else np.array([1.0, 0, 0])
    f = np.cross(left, np.array([0.0, 1.0, 0.0]))
    f[1] = 0.0
    return f / max(np.linalg.norm(f), 1e-9)


def register_loaded(body, scan: Scan, cfg: RegisterConfig, landmarks: Landmarks | None,
                    timings: dict, warnings: list) -> RegistrationResult:
    """Register ``scan`` with ``body`` (see the module doc).

    Raises:
        NotAPersonError: the best body leaves too much of the scan unexplained.
    """
    t = time.perf_counter()
    samples = sample_scan(scan, cfg.fit_points, cfg.dense_points, cfg.seed)
    priors = build_priors(body, cfg.priors)
    midx = model_subset(body.num_vertices, cfg.model_points, cfg.seed)
    rows = frame_rows([samples], [scan.viewpoint], [landmarks], midx)
    prob, energy, logs, names = search(body, rows, samples, scan.viewpoint, landmarks, cfg, fit_config(cfg), priors)
    timings["fit"] = time.perf_counter() - t
    p = {k: v[:1].clone() for k, v in prob.init.items()}
    faces = body.faces.numpy()
    with torch.no_grad():
        out = body(p["pose"], p["shape"], p["global_orient"], p["transl"], vertices=True)
    verts, joints = out.vertices[0].double().numpy(), out.joints[0].double().numpy()
    s2f = scan_to_fit_mm(scan.points, verts, faces)
    far = float((s2f > cfg.not_a_person_cm * 10).mean())
    if far > cfg.not_a_person_frac:
        raise NotAPersonError(f"{scan.source}: {100 * far:.0f}% of the scan is over {cfg.not_a_person_cm:g} cm from "
                              f"the best body found (a person's scan: under {100 * cfg.not_a_person_frac:.0f}%); "
                              "is it a person? crop the scan to the person, or give landmarks with --landmarks")
    metrics = {"scan_to_fit": summary(s2f), "far_fraction": round(far, 4)}
    f2s = fit_to_scan_mm(verts, scan.points)
    metrics["fit_to_scan"] = summary(np.where(f2s < cfg.not_a_person_cm * 10, f2s, np.nan))
    residuals = {"scan_to_fit": s2f.astype(np.float32), "fit_to_scan": f2s.astype(np.float32)}
    offsets = dverts = None
    if cfg.detail == "offsets":
        t = time.perf_counter()
        D, _ = fit_offsets(body, p, rows, cfg.detail_stages)
        offsets = D[0].double().numpy()
        dverts = posed_vertices(body, dict(p, offsets=D))[0].double().numpy()
        residuals["scan_to_fit_detail"] = scan_to_fit_mm(scan.points, dverts, faces).astype(np.float32)
        metrics["scan_to_fit_detail"] = summary(residuals["scan_to_fit_detail"])
        timings["detail"] = time.perf_counter() - t
    for k, v in p.items():
        if not torch.isfinite(v).all():  # never hand back NaN parameters
            raise NotAPersonError(f"{scan.source}: the fit diverged (non-finite {k}); check the scan's units and "
                                  "up axis (--units, --up)")
    return RegistrationResult(
        source=scan.source, body_model=body.name,
        params={k: v[0].numpy() for k, v in p.items()},
        frame={"units": scan.units, "up": scan.up, "input_from_registration": scan.input_from_scan},
        facing=body_facing(body, joints).tolist(),
        landmarks=None if landmarks is None else landmarks.to_dict(),
        detail=cfg.detail, metrics=metrics,
        hypotheses=[{"stage": lg.name, "seconds": round(lg.seconds, 3), "iterations": lg.iterations,
                     "kept": lg.kept} for lg in logs],
        timings={k: round(v, 3) for k, v in timings.items()}, warnings=warnings,
        vertices=verts, detail_vertices=dverts, offsets=offsets, residuals=residuals)
