"""OpenGL renderer on pyrender (EGL or OSMesa, chosen by :mod:`smplify.render.gl_backend`).

The scene stays in OpenCV camera coordinates; the OpenGL camera is placed with the pose
``diag(1, -1, -1)`` (a 180 degree turn about x), which is the only OpenCV -> OpenGL conversion in
smplify. Intrinsics go through ``pyrender.IntrinsicsCamera``, whose pixel convention (``cx = W/2``
is the image centre, pixel centres at half-integers) is the one of :mod:`smplify.camera`.

Lighting mimics the software renderer: one directional light plus ambient, matte material
(metallic 0, roughness 1), mesh colours given in sRGB and linearised for the shader.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from smplify.errors import RenderError
from smplify.render import gl_backend
from smplify.render.interface import Renderer, RenderOutput
from smplify.render.scene import RenderScene, SceneMesh, vertex_normals

__all__ = ["PyrenderRenderer", "srgb_to_linear"]

#: OpenGL camera pose in OpenCV camera coordinates (camera-to-scene): y and z flipped.
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
ZNEAR = 0.05
_GL_LINEAR = 9729


def srgb_to_linear(c) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear (the inverse of the display curve)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


#: uint8 -> uint8: the texture value whose sRGB-linearised value is the 2.2 power of the input.
_TEXTURE_LUT = np.round(255.0 * _linear_to_srgb((np.arange(256) / 255.0) ** 2.2)).astype(np.uint8)


def _gl_uv(uv: np.ndarray) -> np.ndarray:
    """glTF texture coordinates (``v`` down from the top row) -> OpenGL's (``v`` up from the bottom
    row), which pyrender's textures use."""
    return np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1).astype(np.float32)


def _frame_with_z(z: np.ndarray) -> np.ndarray:
    """4x4 pose whose z axis is ``z`` (a unit vector)."""
    z = np.asarray(z, np.float64) / np.linalg.norm(z)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, y, z
    return pose


class PyrenderRenderer(Renderer):
    """Offscreen OpenGL renderer; build once, call :meth:`render` per frame (any size).

    Calls from several threads are serialised (one GL context, made current per call).

    Raises:
        RenderError: on construction, when no OpenGL platform works in this process.
    """

    name = "pyrender"

    def __init__(self) -> None:
        platform = gl_backend.choose_gl_platform()
        if platform is None:
            raise RenderError("no OpenGL platform works here (" + gl_backend.last_failure() + ")")
        import pyrender  # only after the platform is decided

        self.platform = platform
        self._pr = pyrender
        self._offscreen = None
        self._size: tuple[int, int] | None = None
        self._lock = threading.Lock()

    def _renderer(self, width: int, height: int):
        if self._offscreen is None:
            self._offscreen = self._pr.OffscreenRenderer(width, height)
        elif self._size != (width, height):
            self._offscreen.viewport_width = width
            self._offscreen.viewport_height = height
        self._size = (width, height)
        return self._offscreen

    def render(self, scene: RenderScene, *, labels: bool = False) -> RenderOutput:
        """Render ``scene`` (see :class:`~smplify.render.interface.Renderer`)."""
        pr = self._pr
        cam = scene.camera
        W, H = cam.width, cam.height
        a = float(scene.ambient)
        ps = pr.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[a, a, a])
        nodes = []
        zmax = 1.0
        for m in scene.meshes:
            if len(m.faces) == 0:
                continue
            zmax = max(zmax, float(m.vertices[:, 2].max()))
            nodes.append(ps.add(pr.Mesh([self._primitive(m)])))
        ps.add(pr.IntrinsicsCamera(cam.fx, cam.fy, cam.cx, cam.cy, znear=ZNEAR, zfar=2.0 * zmax + 10.0),
               pose=CV_TO_GL)
        # Diffuse term of pyrender's shader is base / pi * intensity * n.l; scale so that it reaches
        # (1 - ambient) of the base colour when the light hits a surface head-on.
        ps.add(pr.DirectionalLight(color=np.ones(3), intensity=math.pi * (1.0 - a)),
               pose=_frame_with_z(np.asarray(scene.light_dir)))
        try:
            with self._lock:
                color, depth, lab = self._draw(ps, scene, nodes, W, H, labels)
        except Exception as e:  # noqa: BLE001 - GL errors come in many types
            raise RenderError(f"OpenGL rendering failed on {self.platform}: {e}") from e
        return self._output(color, depth, lab)

    def _primitive(self, m: SceneMesh):
        """The pyrender primitive of one mesh: matte, coloured by its texture, vertex colours or colour.

        The shader linearises textures with the sRGB curve and encodes its output with a 2.2
        power; the texture goes in through :data:`_TEXTURE_LUT` and vertex colours as their 2.2
        powers, so an unlit textured mesh shows its texture unchanged, as the software renderer does.
        """
        pr = self._pr
        extra = {}
        base = np.append(srgb_to_linear(m.color), 1.0)
        if m.texture is not None:
            base = np.ones(4)
            sampler = pr.Sampler(magFilter=_GL_LINEAR, minFilter=_GL_LINEAR)
            extra["baseColorTexture"] = pr.Texture(source=_TEXTURE_LUT[m.texture], source_channels="RGB",
                                                   sampler=sampler)
        mat = pr.MetallicRoughnessMaterial(baseColorFactor=base, metallicFactor=0.0, roughnessFactor=1.0,
                                           doubleSided=True, **extra)
        colors = None
        if m.texture is None and m.vertex_colors is not None:
            mat.baseColorFactor = np.ones(4)
            colors = np.concatenate([m.vertex_colors.astype(np.float64) ** 2.2, np.ones((len(m.vertices), 1))], 1)
        return pr.Primitive(positions=m.vertices, normals=vertex_normals(m.vertices, m.faces),
                            indices=m.faces.astype(np.uint32), material=mat,
                            texcoord_0=_gl_uv(m.uv) if m.texture is not None else None, color_0=colors)

    def _draw(self, ps, scene: RenderScene, nodes, W: int, H: int, labels: bool):
        pr = self._pr
        r = self._renderer(W, H)
        color, depth = r.render(ps, flags=pr.RenderFlags.SKIP_CULL_FACES | pr.RenderFlags.RGBA)
        lab = None
        if labels:
            seg = self._label_pass(r, ps, scene, nodes)
            lab = (seg[..., 0].astype(np.int32) + 256 * seg[..., 1].astype(np.int32) - 1).astype(np.int16)
        return color, depth, lab

    @staticmethod
    def _output(color: np.ndarray, depth: np.ndarray, lab: np.ndarray | None) -> RenderOutput:
        depth = np.asarray(depth, np.float32)
        if color.shape[2] == 4:
            coverage = np.asarray(color[..., 3], np.float32) / 255.0
            # Multisampled edges (EGL framebuffers): a pixel counts as covered when at least half
            # of it is (the depth buffer's resolve keeps one sample, not the pixel centre).
            mask = coverage >= 0.5
        else:  # OSMesa reads back RGB only, and does not multisample: depth tells coverage
            mask = depth > 0
            coverage = mask.astype(np.float32)
        rgb = np.multiply(color[..., :3], np.float32(1.0 / 255.0), dtype=np.float32)  # background is 0
        if lab is not None:
            lab[~mask] = -1
        return RenderOutput(rgb, depth, mask, coverage, lab)

    def _label_pass(self, r, ps, scene: RenderScene, nodes) -> np.ndarray:
        """Segmentation colours ``(H, W, 3)`` uint8 (mesh i -> i + 1 in R + 256 G).

        pyrender's SEG pass always culls back faces, so the meshes go in with both windings.
        """
        pr = self._pr
        for n in nodes:
            ps.remove_node(n)
        seg = {}
        for i, m in enumerate(x for x in scene.meshes if len(x.faces)):
            f = m.faces.astype(np.uint32)
            prim = pr.Primitive(positions=m.vertices, indices=np.concatenate([f, f[:, ::-1]]),
                                material=pr.MetallicRoughnessMaterial())
            seg[ps.add(pr.Mesh([prim]))] = np.array([(i + 1) % 256, (i + 1) // 256, 0], np.uint8)
        seg_color, _ = r.render(ps, flags=pr.RenderFlags.SEG, seg_node_map=seg)
        return seg_color

    def close(self) -> None:
        """Free the GL context (the renderer can still be used; it makes a new one)."""
        if self._offscreen is not None:
            self._offscreen.delete()
            self._offscreen = None
            self._size = None
