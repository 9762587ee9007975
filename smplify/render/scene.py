"""What to draw: meshes in OpenCV camera coordinates plus the pinhole camera that sees them.

Everything here is in OpenCV camera coordinates (x right, y down, z forward, metres) and pixels;
the conversion to OpenGL's axes happens only inside the pyrender renderer. A :class:`RenderScene`
is what every renderer takes; :func:`side_view_scene` builds the side view of the same bodies.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from smplify.camera import Camera
from smplify.errors import ShapeError

__all__ = ["SceneMesh", "RenderScene", "vertex_normals", "group_up", "side_view_transform", "side_view_scene"]


@dataclasses.dataclass(frozen=True, eq=False)
class SceneMesh:
    """One triangle mesh to draw.

    The surface colour is ``texture`` sampled at ``uv`` when both are given, else
    ``vertex_colors`` interpolated over the faces when given, else ``color``; the scene's lighting
    shades it either way (a :class:`RenderScene` with ``ambient=1`` draws it unlit).

    Attributes:
        vertices: ``(V, 3)`` float32, metres, OpenCV camera coordinates of the scene's camera.
        faces: ``(F, 3)`` int32 vertex indices (either winding; renderers draw both sides).
        color: RGB in [0, 1].
        vertex_colors: ``(V, 3)`` float32 RGB in [0, 1] (sRGB, like ``color``), or ``None``.
        uv: ``(V, 2)`` float32 texture coordinates, glTF's convention: ``(0, 0)`` is the
            top-left corner of ``texture``, ``u`` to the right, ``v`` down. A mesh with a texture
            seam repeats the seam's vertices, one per side.
        texture: ``(Ht, Wt, 3)`` uint8 RGB, repeated outside ``[0, 1]``, or ``None``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[float, float, float] = (0.7, 0.7, 0.7)
    vertex_colors: np.ndarray | None = None
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(np.asarray(self.vertices, np.float32))
        f = np.ascontiguousarray(np.asarray(self.faces, np.int32))
        if v.ndim != 2 or v.shape[1] != 3:
            raise ShapeError(f"mesh vertices have shape {v.shape}, expected (V, 3)")
        if f.ndim != 2 or f.shape[1] != 3:
            raise ShapeError(f"mesh faces have shape {f.shape}, expected (F, 3)")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ShapeError(f"mesh faces index vertices 0..{int(f.max())}, but there are {len(v)} vertices")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "color", tuple(float(c) for c in self.color))
        self._check_appearance(len(v))

    def _check_appearance(self, n: int) -> None:
        if self.vertex_colors is not None:
            c = np.ascontiguousarray(np.asarray(self.vertex_colors, np.float32))
            if c.shape != (n, 3):
                raise ShapeError(f"vertex colours have shape {c.shape}, expected ({n}, 3)")
            object.__setattr__(self, "vertex_colors", c)
        if (self.uv is None) != (self.texture is None):
            raise ShapeError("a textured mesh needs both uv and texture")
        if self.uv is not None:
            uv = np.ascontiguousarray(np.asarray(self.uv, np.float32))
            tex = np.ascontiguousarray(np.asarray(self.texture))
            if uv.shape != (n, 2):
                raise ShapeError(f"uv has shape {uv.shape}, expected ({n}, 2)")
            if tex.dtype != np.uint8 or tex.ndim != 3 or tex.shape[2] != 3 or min(tex.shape[:2]) < 1:
                raise ShapeError(f"texture is {tex.dtype} {tex.shape}, expected (H, W, 3) uint8 RGB")
            object.__setattr__(self, "uv", uv)
            object.__setattr__(self, "texture", tex)


@dataclasses.dataclass(frozen=True, eq=False)
class RenderScene:
    """Meshes seen by a pinhole camera at the origin looking along +z (OpenCV axes).

    Attributes:
        meshes: the meshes, all sharing one depth buffer when drawn.
        camera: intrinsics and image size of the picture to render.
        light_dir: ``(3,)`` unit vector from the surface towards the (directional) light, in the
            camera frame; the default comes from above-left of the camera.
        ambient: ambient light fraction in [0, 1].
    """

    meshes: tuple[SceneMesh, ...]
    camera: Camera
    light_dir: tuple[float, float, float] = (-0.30, -0.45, -0.84)
    ambient: float = 0.35

    def __post_init__(self) -> None:
        object.__setattr__(self, "meshes", tuple(self.meshes))
        d = np.asarray(self.light_dir, np.float64)
        object.__setattr__(self, "light_dir", tuple((d / np.linalg.norm(d)).tolist()))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals.

    Args:
        vertices: ``(V, 3)`` positions.
        faces: ``(F, 3)`` indices; counter-clockwise (seen from outside) faces give outward normals.
    Returns:
        ``(V, 3)`` float32 unit normals (``(0, 0, -1)``, towards the camera, for unused vertices).
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    # each face's normal summed into its three corners: bincount is ~10x faster than np.add.at
    # (the overlay video computes this for every person of every frame)
    idx = f.reshape(-1)
    fn3 = np.repeat(fn, 3, axis=0)
    n = np.stack([np.bincount(idx, weights=fn3[:, c], minlength=len(v)) for c in range(3)], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    out = np.where(length > 1e-20, n / np.maximum(length, 1e-20), np.array([0.0, 0.0, -1.0]))
    return out.astype(np.float32)


def group_up(up_vectors: Sequence[np.ndarray] | None = None, max_tilt_deg: float = 60.0) -> np.ndarray:
    """The group's vertical ("up") direction in camera coordinates.

    Args:
        up_vectors: per-person up directions in camera coordinates (e.g. each body's model-frame
            ``+y`` rotated by its ``global_orient``), or ``None``.
        max_tilt_deg: if their mean leans more than this from the image's up (``-y``), e.g. for
            people lying down, the image's up is used instead.
    Returns:
        ``(3,)`` float64 unit vector.
    """
    image_up = np.array([0.0, -1.0, 0.0])
    if not up_vectors:
        return image_up
    m = np.mean([np.asarray(u, np.float64) / max(np.linalg.norm(u), 1e-12) for u in up_vectors], axis=0)
    if np.linalg.norm(m) < 1e-6:
        return image_up
    m = m / np.linalg.norm(m)
    if np.degrees(np.arccos(np.clip(m @ image_up, -1.0, 1.0))) > max_tilt_deg:
        return image_up
    return m


def side_view_transform(scene: RenderScene, up: np.ndarray | None = None,
                        margin: float = 1.15) -> tuple[np.ndarray, np.ndarray, float]:
    """The rigid map ``X' = A @ (X - c) + (0, 0, d)`` from the camera frame to the side camera's.

    ``c`` is the centre of the group's bounding box, ``A``'s rows are the side camera's axes in
    the original frame: x = ``f`` (the horizontal direction from the camera to the group, so the
    original depth grows to the right), y = ``-up``, z = ``up x f`` (looking back along the
    original -x: the side camera sits on the group's right). ``d`` is the original distance to
    ``c``, or more if the group would not fit in the picture with ``margin`` room.

    Returns:
        ``(A (3, 3), c (3,), d)``, metres.
    """
    cam = scene.camera
    u = np.asarray(up if up is not None else (0.0, -1.0, 0.0), np.float64)
    u = u / np.linalg.norm(u)
    allv = np.concatenate([m.vertices for m in scene.meshes]).astype(np.float64)
    c = 0.5 * (allv.min(0) + allv.max(0))
    f = c - (c @ u) * u
    if np.linalg.norm(f) < 1e-6:
        f = np.array([0.0, 0.0, 1.0]) - u[2] * u
    f = f / np.linalg.norm(f)
    A = np.stack([f, -u, np.cross(u, f)])
    local = (allv - c) @ A.T
    half_w = 0.5 * cam.width / cam.fx
    half_h = 0.5 * cam.height / cam.fy
    ext_x = np.abs(local[:, 0]).max() * margin
    ext_y = np.abs(local[:, 1]).max() * margin
    # Near parts of the group (negative local z) sit closer to the side camera and need more room.
    need = max(ext_x / half_w, ext_y / half_h) + max(0.0, -float(local[:, 2].min()))
    d = max(float(np.linalg.norm(c)), need, 0.5)
    return A, c, d


def side_view_scene(scene: RenderScene, up: np.ndarray | None = None, margin: float = 1.15) -> RenderScene:
    """The same meshes seen by a camera turned 90 degrees about the group's vertical axis.

    The vertical axis passes through the centre of the group's bounding box. The side camera
    sits on the group's right (the original camera's +x side) looking back at it, with the
    original depth axis pointing to the right of the side picture (so the original camera is off
    the left edge) and ``up`` pointing up. It keeps the original intrinsics and distance to the
    group, moving back only if the group would not fit (see :func:`side_view_transform`).

    Args:
        scene: the original scene.
        up: ``(3,)`` the group's up direction in the original camera frame (default: ``-y``).
        margin: extra room around the group when deciding whether it fits.
    Returns:
        A scene with the transformed meshes and the same camera (the principal point centred).
    """
    cam = scene.camera
    if not scene.meshes:
        return scene
    A, c, d = side_view_transform(scene, up, margin)
    offset = np.array([0.0, 0.0, d])
    meshes = tuple(dataclasses.replace(m, vertices=((m.vertices.astype(np.float64) - c) @ A.T + offset)
                                       .astype(np.float32)) for m in scene.meshes)
    side_cam = Camera(cam.fx, cam.fy, cam.width / 2.0, cam.height / 2.0, cam.width, cam.height)
    return RenderScene(meshes, side_cam, scene.light_dir, scene.ambient)
