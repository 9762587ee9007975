"""Synthetic scans with exact truth, for the tests and tests/benchmarks/bench_register.py.

A subject is anny posed from the held-out test split of the pose corpus (its mocap root
orientation, then a random turn about the up axis), with a random shape, dressed with
clothing-like offsets along the posed normals: a smooth field of 0-3 cm over the body (attached
to the rest pose, so it moves with the body; a quarter of it on the head, none on the hands),
and on some subjects a loose skirt / coat hem, pushed out horizontally up to 5 cm from the hips
down to above the knees. Scans of the dressed surface:

- ``full``: 30k points resampled by area, 3 mm noise along each point's normal and across, 5 %
  of the surface removed in a few round holes;
- ``depth``: a 640x480 depth image (real renders, 60 degree field of view) from a random side,
  1 mm quantised, as a depth camera gives it, plus its intrinsics;
- ``sparse``: 5k points by area, 3 mm noise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

SCAN_TYPES = ("full", "depth", "sparse")


@dataclasses.dataclass
class Subject:
    pose: np.ndarray           # (30, 3)
    shape: np.ndarray          # (15,)
    global_orient: np.ndarray  # (3,)
    transl: np.ndarray         # (3,)
    vertices: np.ndarray       # (V, 3) undressed truth
    dressed: np.ndarray        # (V, 3)
    faces: np.ndarray
    loose: bool

    @property
    def facing(self) -> np.ndarray:
        import roma

        f = roma.rotvec_to_rotmat(torch.tensor(self.global_orient, dtype=torch.float64)).numpy()[:, 2]
        return f


def random_shape(body, rng) -> np.ndarray:
    s = body.shape_default.numpy().astype(np.float64).copy()
    names = body.shape_names
    for i, n in enumerate(names):
        if n == "age":
            s[i] = rng.uniform(0.55, 0.95)
        elif i < 6:
            s[i] = rng.uniform(0.15, 0.85)
        else:
            s[i] = np.clip(rng.normal(0, 0.3), -0.8, 0.8)
    return s


def _normals(v, f):
    from smplify.render.scene import vertex_normals

    return vertex_normals(v.astype(np.float32), f).astype(np.float64)


def clothing_offsets(body, rest: np.ndarray, posed: np.ndarray, faces: np.ndarray, rng, loose: bool) -> np.ndarray:
    """``(V, 3)`` posed-space offsets (see the module doc)."""
    k = rng.normal(size=(4, 3)) * 4.0
    ph = rng.uniform(0, 2 * math.pi, 4)
    f = np.cos(rest @ k.T + ph).sum(1) / 2.0
    mag = 0.015 + 0.015 * np.tanh(f)                   # 0-3 cm, smooth
    parts = body.part_names
    vp = body.vertex_part.numpy()
    head = np.isin(vp, [parts.index("head")])
    hands = np.isin(vp, [i for i, n in enumerate(parts) if n.endswith("hand")])
    mag[head] *= 0.25
    mag[hands] = 0.0
    off = _normals(posed, faces) * mag[:, None]
    if loose:
        thigh = np.isin(vp, [i for i, n in enumerate(parts) if n.endswith("thigh")])
        pelvis_y = posed[np.isin(vp, [parts.index("pelvis")])][:, 1].mean()
        drop = np.clip((pelvis_y - posed[:, 1]) / 0.35, 0, 1)
        centre = posed[thigh].mean(0)
        radial = posed - centre
        radial[:, 1] = 0
        radial /= np.linalg.norm(radial, axis=1, keepdims=True).clip(1e-9)
        off[thigh] += (0.05 * drop[thigh])[:, None] * radial[thigh]
    return off


def make_subject(body, rng, poses: np.ndarray, orients: np.ndarray) -> Subject:
    import roma

    i = int(rng.integers(len(poses)))
    shape = random_shape(body, rng)
    yaw = rng.uniform(-math.pi, math.pi)
    Rg = roma.rotvec_to_rotmat(torch.tensor(orients[i], dtype=torch.float64))
    Ry = roma.rotvec_to_rotmat(torch.tensor([0.0, yaw, 0.0], dtype=torch.float64))
    go = roma.rotmat_to_rotvec(Ry @ Rg).float()
    p = {"pose": torch.tensor(poses[i], dtype=torch.float32)[None], "shape": torch.tensor(shape, dtype=torch.float32)[None],
         "global_orient": go[None], "transl": torch.tensor(rng.normal(0, 0.3, 3), dtype=torch.float32)[None]}
    with torch.no_grad():
        v = body(**p, vertices=True).vertices[0].double().numpy()
        z = torch.zeros(1, 3)
        rest = body(torch.zeros(1, 30, 3), p["shape"], z, z, vertices=True).vertices[0].double().numpy()
    faces = body.faces.numpy()
    loose = bool(rng.random() < 0.35)
    off = clothing_offsets(body, rest, v, faces, rng, loose)
    return Subject(poses[i], shape, go.numpy(), p["transl"][0].numpy(), v, v + off, faces, loose)


def _holes(points: np.ndarray, rng, frac: float, n_holes: int = 6) -> np.ndarray:
    """Keep-mask removing about ``frac`` of the points in ``n_holes`` round holes."""
    from scipy.spatial import cKDTree

    keep = np.ones(len(points), bool)
    tree = cKDTree(points)
    per = int(frac * len(points) / n_holes)
    for c in rng.choice(len(points), n_holes, replace=False):
        _, nn = tree.query(points[c], k=per)
        keep[nn] = False
    return keep


def _surface_samples(s: Subject, n: int, rng):
    import trimesh

    m = trimesh.Trimesh(s.dressed, s.faces, process=False, validate=False)
    pts, fi = trimesh.sample.sample_surface(m, n, seed=int(rng.integers(1 << 31)))
    return pts, m.face_normals[fi]


def full_scan(s: Subject, rng, n: int = 30000, noise: float = 0.003, holes: float = 0.05):
    pts, nrm = _surface_samples(s, n, rng)
    pts = pts + rng.normal(0, noise, pts.shape)
    keep = _holes(pts, rng, holes)
    return {"points": pts[keep], "normals": nrm[keep]}


def sparse_scan(s: Subject, rng, n: int = 5000, noise: float = 0.003):
    pts, nrm = _surface_samples(s, n, rng)
    return {"points": pts + rng.normal(0, noise, pts.shape), "normals": nrm}


def depth_scan(s: Subject, rng, width: int = 640, height: int = 480, fov_deg: float = 60.0, dist: float = 2.6):
    """``{"depth" (H, W) metres, "camera", "R", "eye"}``: the dressed body seen from a random side."""
    from smplify.camera import Camera
    from smplify.register.render_mesh import look_at, to_camera
    from smplify.render.renderer import get_renderer
    from smplify.render.scene import RenderScene, SceneMesh

    cam = Camera.from_fov(width, height, fov_deg)
    a = rng.uniform(0, 2 * math.pi)
    centre = s.dressed.mean(0)
    eye = centre + np.array([dist * math.sin(a), rng.uniform(-0.2, 0.4), dist * math.cos(a)])
    R = look_at(eye, centre)
    out = get_renderer("auto").render(RenderScene((SceneMesh(to_camera(s.dressed, R, eye), s.faces),), cam))
    depth = np.where(out.mask, np.round(out.depth * 1000.0) / 1000.0, 0.0).astype(np.float32)
    return {"depth": depth, "camera": cam, "R": R, "eye": eye}


def test_subjects(body, n: int, seed: int = 0):
    from smplify.priors.corpus import load_corpus

    poses, orients = load_corpus("test", "anny", with_global=True)
    rng = np.random.default_rng(seed)
    return [make_subject(body, rng, poses, orients) for _ in range(n)], rng
