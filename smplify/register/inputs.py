"""Read a scan: a mesh or point cloud file, a depth image with intrinsics, or arrays.

Formats: PLY, OBJ, GLB/GLTF, OFF, STL (meshes or clouds, through trimesh); XYZ / PTS / TXT (text
columns ``x y z [r g b | nx ny nz]``, PTS with its count line and intensity column); NPY
(``(N, 3)`` points, ``(N, 6)`` with colours or normals, or ``(H, W)`` depth); depth images PNG16 /
EXR / NPY / TIFF with ``intrinsics`` (:mod:`smplify.register.depth`). The result is a
:class:`~smplify.register.scan.Scan` in metres, +y up (:mod:`smplify.register.units`).

Repairs are said in :attr:`Scan.warnings`: NaN / infinite points dropped, degenerate triangles
dropped (a mesh with none left is read as its vertices). What cannot be registered raises
:class:`~smplify.register.errors.ScanError` naming the file and the fix.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smplify.camera import Camera, parse_intrinsics
from smplify.errors import InputFileError
from smplify.register import units as U
from smplify.register.depth import depth_to_points, read_depth
from smplify.register.errors import ScanError
from smplify.register.scan import Scan

__all__ = ["MESH_SUFFIXES", "TEXT_SUFFIXES", "read_scan", "scan_from_arrays", "MIN_POINTS"]

MESH_SUFFIXES = (".ply", ".obj", ".glb", ".gltf", ".off", ".stl")
TEXT_SUFFIXES = (".xyz", ".pts", ".txt")
#: fewer points than this cannot pin a body (its 15 shape and 93 pose values)
MIN_POINTS = 200


def _colors01(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, np.float32)[:, :3]
    return np.clip(c / 255.0 if c.max() > 1.0 + 1e-6 else c, 0.0, 1.0)


def _read_trimesh(path: Path) -> dict:
    import trimesh

    try:
        obj = trimesh.load(str(path), process=False)
    except Exception as e:  # noqa: BLE001 - trimesh raises many kinds for a bad file
        raise InputFileError(f"{path}: not a readable mesh or point cloud ({type(e).__name__}: {e})") from None
    if isinstance(obj, trimesh.Scene):
        geoms = list(obj.dump()) if obj.geometry else []
        meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh)]
        if meshes:
            obj = trimesh.util.concatenate(meshes)
        elif geoms:
            obj = geoms[0]
        else:
            raise ScanError(f"{path}: the file holds no geometry; export the scan as a mesh or point cloud")
    out = {"points": np.asarray(obj.vertices, np.float64)}
    if isinstance(obj, trimesh.Trimesh) and len(obj.faces):
        out["faces"] = np.asarray(obj.faces, np.int64)
        vis = obj.visual
        if getattr(vis, "kind", None) == "texture":
            try:
                vis = vis.to_color()
            except Exception:  # noqa: BLE001 - a texture we cannot sample: no colours
                vis = None
        if vis is not None and getattr(vis, "kind", None) == "vertex":
            out["colors"] = _colors01(vis.vertex_colors)
    else:
        cols = getattr(obj, "colors", None)
        if cols is not None and len(cols) == len(out["points"]):
            out["colors"] = _colors01(cols)
    return out


def _split_columns(a: np.ndarray, path: Path) -> dict:
    """``(N, C)`` columns -> points and colours or normals (see the module doc)."""
    if a.ndim != 2 or a.shape[1] < 3:
        raise InputFileError(f"{path}: expected rows of x y z [r g b | nx ny nz], got an array of shape "
                             f"{a.shape}")
    out = {"points": a[:, :3].astype(np.float64)}
    rest = a[:, 3:]
    if rest.shape[1] == 4:                      # PTS: intensity r g b
        rest = rest[:, 1:]
    if rest.shape[1] >= 3:
        r = rest[:, :3].astype(np.float64)
        fin = np.isfinite(r).all(1)
        norms = np.linalg.norm(r[fin], axis=1) if fin.any() else np.zeros(1)
        if fin.any() and np.allclose(norms, 1.0, atol=0.02) and (r[fin] < 0).any():
            out["normals"] = r
        else:
            out["colors"] = _colors01(np.nan_to_num(r))
    return out


def _read_text(path: Path) -> dict:
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as e:
        raise InputFileError(f"{path}: cannot read ({e.strerror or e})") from None
    if lines and len(lines[0].replace(",", " ").split()) == 1:    # PTS count line
        lines = lines[1:]
    if not any("," in ln for ln in lines):     # numpy's C parser: the same floats, 4x faster
        try:
            a = np.loadtxt(lines, np.float64, comments="#", ndmin=2)
            if a.size:
                return _split_columns(a, path)
        except ValueError:                       # ragged rows or words: the general reader below
            pass
    rows = [ln.replace(",", " ").split() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        return {"points": np.zeros((0, 3))}
    width = min(len(r) for r in rows)
    try:
        a = np.array([r[:width] for r in rows], np.float64)
    except ValueError:
        raise InputFileError(f"{path}: expected numeric columns x y z [...] on every line") from None
    return _split_columns(a, path)


def _read_array_file(path: Path, camera: Camera | str | None, depth_unit: float | None) -> dict:
    try:
        a = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise InputFileError(f"{path}: not a readable .npy file ({e})") from None
    if a.ndim == 2 and (camera is not None or a.shape[1] not in (3, 4, 6, 7)):  # an (H, W) depth map
        return _from_depth(path, camera, depth_unit)
    return _split_columns(a, path)


def _from_depth(path: Path, camera: Camera | str | None, depth_unit: float | None,
                stride: int = 1) -> dict:
    depth = read_depth(path, depth_unit)
    H, W = depth.shape
    if camera is None:
        raise InputFileError(f"{path}: a depth image needs its camera's intrinsics; give "
                             "--intrinsics fx,fy,cx,cy (pixels)")
    if isinstance(camera, str):
        camera = parse_intrinsics(camera, W, H)
    pts, _ = depth_to_points(depth, camera, stride)
    return {"points": pts, "viewpoint": np.zeros(3), "camera_up": np.array([0.0, -1.0, 0.0])}


def _clean(d: dict, source: str, warnings: list) -> dict:
    pts = d["points"]
    ok = np.isfinite(pts).all(1)
    if not ok.all():
        warnings.append(f"{int((~ok).sum())} of {len(pts)} points were NaN or infinite and were dropped")
    faces = d.get("faces")
    if faces is not None:
        if not ok.all():
            faces = faces[ok[faces].all(1)]
        remap = np.cumsum(ok) - 1
        faces = remap[faces]
    keep = {k: (v[ok] if isinstance(v, np.ndarray) and len(v) == len(pts) and k != "viewpoint" else v)
            for k, v in d.items()}
    keep["faces"] = faces
    if len(keep["points"]) < MIN_POINTS:
        raise ScanError(f"{source}: the scan has {len(keep['points'])} usable points, fewer than "
                        f"{MIN_POINTS}; a registration needs a denser scan of the whole person")
    if faces is not None:
        v = keep["points"]
        area = 0.5 * np.linalg.norm(np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]]), axis=1)
        good = area > 1e-12 * max(np.ptp(v, axis=0).max() ** 2, 1e-30)
        if not good.all():
            warnings.append(f"{int((~good).sum())} of {len(faces)} triangles were degenerate (zero area) "
                            "and were dropped")
        keep["faces"] = faces[good] if good.any() else None
        if not good.any():
            warnings.append("no triangle had any area: the mesh is read as a point cloud of its vertices")
    return keep


def scan_from_arrays(points: np.ndarray, *, faces=None, normals=None, colors=None, viewpoint=None,
                     camera_up=None, units: str | None = None, up: str | None = None,
                     source: str = "array", warnings: list | None = None) -> Scan:
    """A :class:`Scan` from arrays in the input's own units and axes (see the module doc).

    Args:
        points: ``(N, 3)``. faces: ``(F, 3)`` or ``None``. normals, colors: ``(N, 3)`` or ``None``.
        viewpoint: ``(3,)`` sensor position of a single-view scan, input coordinates.
        camera_up: ``(3,)`` the sensor's up (a depth camera's ``-y``), the up axis's default.
        units: ``"m"``/``"cm"``/``"mm"`` or ``None`` (detected). up: an axis name or ``None``.
    """
    warn = list(warnings or [])
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ScanError(f"{source}: points have shape {pts.shape}, expected (N, 3)")
    d = {"points": pts, "faces": None if faces is None else np.asarray(faces, np.int64),
         "normals": None if normals is None else np.asarray(normals, np.float64),
         "colors": None if colors is None else _colors01(colors), "viewpoint": viewpoint}
    d = {k: v for k, v in d.items() if v is not None or k == "faces"}
    d = _clean(d, source, warn)
    pts = d["points"]
    if units is None:
        unit, scale = U.detect_units(pts, source)
        unit_s = f"{unit} (detected)"
    else:
        scale, unit_s = U.check_units(pts, units, source), f"{units} (given)"
    if up is not None:
        R, up_s = U.up_rotation(up), f"{up} (given)"
    elif camera_up is not None:
        R, up_s = U.rotation_to_y(camera_up), "camera -y (depth image)"
    else:
        axis, name = U.estimate_up(pts)
        R, up_s = U.rotation_to_y(axis), f"{name} (estimated)"
    scan = Scan(points=(pts * scale) @ R.T, faces=d.get("faces"), source=source, units=unit_s, up=up_s,
                scale_to_m=scale, rotation=R, warnings=warn)
    if d.get("normals") is not None:
        n = d["normals"] @ R.T
        scan.normals = n / np.linalg.norm(n, axis=1, keepdims=True).clip(1e-12)
    if d.get("colors") is not None:
        scan.colors = d["colors"]
    if d.get("viewpoint") is not None:
        scan.viewpoint = (np.asarray(d["viewpoint"], np.float64) * scale) @ R.T
    return scan


def read_scan(path: str | Path, *, units: str | None = None, up: str | None = None,
              intrinsics: str | Camera | None = None, depth_unit: float | None = None) -> Scan:
    """Read one scan file (see the module doc for the formats).

    Args:
        path: the file. units, up: see :func:`scan_from_arrays`.
        intrinsics: ``"fx,fy,cx,cy"`` or a :class:`~smplify.camera.Camera`, for depth images.
        depth_unit: metres per stored depth unit (default: mm for integer images, m for float).
    Raises:
        InputFileError / ScanError: a missing, unreadable or unregistrable file.
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"{path}: no such file; give the path of a scan (PLY, OBJ, GLB, XYZ, PTS, "
                             "NPY) or of a depth image with --intrinsics")
    s = path.suffix.lower()
    if s in (".png", ".exr", ".tif", ".tiff"):
        d = _from_depth(path, intrinsics, depth_unit)
    elif s == ".npy":
        d = _read_array_file(path, intrinsics, depth_unit)
    elif s in MESH_SUFFIXES:
        d = _read_trimesh(path)
    elif s in TEXT_SUFFIXES:
        d = _read_text(path)
    else:
        raise InputFileError(f"{path}: unknown scan format {s!r}; use PLY, OBJ, GLB, OFF, STL, XYZ, PTS, "
                             "NPY, or a depth image (PNG16, EXR, NPY) with --intrinsics")
    if s == ".glb" or s == ".gltf":
        up = up or "+y"  # glTF is y-up by specification
    return scan_from_arrays(d["points"], faces=d.get("faces"), normals=d.get("normals"),
                            colors=d.get("colors"), viewpoint=d.get("viewpoint"),
                            camera_up=d.get("camera_up"), units=units, up=up, source=str(path))
