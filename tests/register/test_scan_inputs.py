"""Reading scans: formats, units, up axis, depth images, and bad input as one clear error."""

import numpy as np
import pytest
import trimesh

from smplify.errors import InputFileError, SmplifyError
from smplify.register.errors import ScanError
from smplify.register.inputs import read_scan, scan_from_arrays
from smplify.register.units import estimate_up


def _person_cloud(n=3000, seed=0):
    """A crude standing 'person': a 1.7 m tall capsule-ish cloud, y up, wider at the shoulders."""
    rng = np.random.default_rng(seed)
    # more surface above mid-height (torso, arms, head) than below (legs), as on a body
    y = np.where(rng.random(n) < 0.62, rng.uniform(0.85, 1.7, n), rng.uniform(0, 0.85, n))
    r = np.where(y > 0.9, 0.18, 0.1)
    a = rng.uniform(0, 2 * np.pi, n)
    return np.stack([r * np.cos(a), y, 0.6 * r * np.sin(a)], 1)


def test_units_detected_and_wrong_units_refused(tmp_path):
    pts = _person_cloud() * 1000.0
    np.save(tmp_path / "mm.npy", pts)
    s = read_scan(tmp_path / "mm.npy")
    assert s.units.startswith("mm") and s.height() == pytest.approx(1.7, rel=0.02)
    with pytest.raises(ScanError, match="1.7e\\+03 m|1700|--units mm"):
        read_scan(tmp_path / "mm.npy", units="m")  # a 1700 m person
    np.save(tmp_path / "room.npy", _person_cloud() * 20)
    with pytest.raises(ScanError, match="units"):
        read_scan(tmp_path / "room.npy")


def test_empty_and_nan_clouds(tmp_path):
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    with pytest.raises(ScanError, match="usable points"):
        read_scan(tmp_path / "empty.npy")
    np.save(tmp_path / "nan.npy", np.full((5000, 3), np.nan))
    with pytest.raises(ScanError, match="usable points"):
        read_scan(tmp_path / "nan.npy")
    pts = _person_cloud()
    pts[::10] = np.nan
    s = scan_from_arrays(pts, units="m", up="+y")
    assert np.isfinite(s.points).all() and len(s.points) == 2700
    assert any("NaN" in w for w in s.warnings)


def test_text_formats_and_colours(tmp_path):
    pts = _person_cloud()
    rgb = np.tile([255, 0, 0], (len(pts), 1))
    np.savetxt(tmp_path / "c.xyz", np.hstack([pts, rgb]), fmt="%.5f")
    s = read_scan(tmp_path / "c.xyz", up="+y")
    assert s.colors is not None and np.allclose(s.colors[0], [1, 0, 0])
    lines = [str(len(pts))] + [f"{x} {y} {z} 10 0 255 0" for x, y, z in pts]
    (tmp_path / "c.pts").write_text("\n".join(lines))
    s = read_scan(tmp_path / "c.pts", up="+y")
    assert np.allclose(s.colors[0], [0, 1, 0]) and len(s.points) == len(pts)
    # comma-separated: its first row is a point, not a PTS count line
    (tmp_path / "k.xyz").write_text("\n".join(f"{x},{y},{z}" for x, y, z in pts))
    s = read_scan(tmp_path / "k.xyz", up="+y", units="m")
    assert len(s.points) == len(pts) and np.allclose(s.to_input(s.points), pts, atol=1e-9)
    # ragged rows: every row's first columns (the general reader)
    (tmp_path / "r.xyz").write_text("\n".join(f"{x} {y} {z}" + (" 1 2 3" if i % 2 else "") for i, (x, y, z) in enumerate(pts)))
    assert len(read_scan(tmp_path / "r.xyz", up="+y").points) == len(pts)


def test_mesh_with_degenerate_faces(tmp_path):
    m = trimesh.creation.capsule(height=1.4, radius=0.2)
    faces = np.vstack([m.faces, [[0, 0, 1], [2, 2, 2]]])
    trimesh.Trimesh(m.vertices, faces, process=False).export(tmp_path / "m.ply")
    s = read_scan(tmp_path / "m.ply", up="+z")
    assert s.is_mesh and len(s.faces) == len(m.faces)
    assert any("degenerate" in w for w in s.warnings)
    # every triangle degenerate: read as a cloud of its vertices
    v = _person_cloud(600)
    s = scan_from_arrays(v, faces=np.zeros((10, 3), np.int64), units="m", up="+y")
    assert not s.is_mesh


def test_up_axis_estimated_from_shape():
    pts = _person_cloud()
    z_up = pts[:, [0, 2, 1]] * np.array([1, -1, 1])  # y up -> z up
    axis, name = estimate_up(z_up)
    assert name == "+z"
    s = scan_from_arrays(z_up, units="m")
    assert np.ptp(s.points[:, 1]) == pytest.approx(1.7, rel=0.02)
    assert s.points[:, 1][np.abs(s.points[:, 0]) > 0.15].mean() > 0.9  # shoulders up


def test_depth_png16_and_errors(tmp_path):
    import cv2

    d = np.zeros((48, 64), np.uint16)
    d[10:20, 20:30] = 2000           # 100 pixels at 2 m
    cv2.imwrite(str(tmp_path / "d.png"), d)
    with pytest.raises(InputFileError, match="--intrinsics"):
        read_scan(tmp_path / "d.png")
    with pytest.raises(ScanError, match="usable points"):
        read_scan(tmp_path / "d.png", intrinsics="50,50,32,24")
    d = np.zeros((480, 640), np.uint16)
    d[110:470, 280:360] = 1200       # a person in the lower part of the picture
    cv2.imwrite(str(tmp_path / "p.png"), d)
    s = read_scan(tmp_path / "p.png", intrinsics="300,300,320,240", units="m")
    assert s.viewpoint is not None and s.up.startswith("camera")
    assert np.ptp(s.points[:, 1]) == pytest.approx(360 / 300 * 1.2, rel=0.03)
    # camera y down -> registration +y up: rows below the image centre are below the sensor
    assert s.points[:, 1].mean() < s.viewpoint[1] - 0.2
    with pytest.raises(SmplifyError):
        read_scan(tmp_path / "p.png", intrinsics="300,300")


def test_depth_exr(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    d = np.zeros((480, 640), np.float32)
    d[60:420, 280:360] = 1.2
    with OpenEXR.File({"type": OpenEXR.scanlineimage}, {"Z": d}) as f:
        f.write(str(tmp_path / "d.exr"))
    s = read_scan(tmp_path / "d.exr", intrinsics="300,300,320,240", units="m")
    assert np.allclose(np.median(np.linalg.norm(s.points - s.viewpoint, axis=1)), 1.25, rtol=0.05)


def test_unknown_format(tmp_path):
    (tmp_path / "x.abc").write_text("1 2 3")
    with pytest.raises(InputFileError, match="unknown scan format"):
        read_scan(tmp_path / "x.abc")
