"""Software renderer: z-buffered triangles with smooth Lambert shading, in numpy.

Used when no OpenGL platform works (and when asked for). Same interface and same pictures (up to
antialiasing and the specular highlight) as the pyrender renderer:

- coverage: a pixel is covered when its centre ``(x + 0.5, y + 0.5)`` lies inside the projected
  triangle (OpenGL's rule, without its tie-breaking on shared edges, which a z-buffer does not
  need);
- depth: camera-space z interpolated perspective-correctly (``1/z`` is linear on screen), the
  nearest surface of all meshes wins (one depth buffer for everybody);
- shading: vertex normals interpolated perspective-correctly, ``ambient + (1 - ambient) * n.l``
  on the linearised colour (the mesh's colour, vertex colours or texture), then the display gamma
  (1/2.2) like pyrender's shader; surfaces seen from behind are lit from their visible side.

Triangles with a vertex closer than :data:`ZNEAR` to the camera plane are dropped (no clipping).
The rasteriser is vectorised: for every (triangle, pixel row of its bounding box) it solves for
the span of pixel centres inside the three edges, expands the spans into fragments (in chunks of
about :data:`CHUNK`), and merges each chunk's nearest fragments into the depth buffer.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.render.interface import Renderer, RenderOutput
from smplify.render.sampling import sample_texture
from smplify.render.scene import RenderScene, vertex_normals

__all__ = ["SoftwareRenderer", "rasterize", "Fragments", "ZNEAR", "CHUNK"]

ZNEAR = 0.05
CHUNK = 3_000_000


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


@dataclasses.dataclass(frozen=True)
class Fragments:
    """The nearest surface at each covered pixel (row-major order of the covered pixels).

    Attributes:
        ys, xs: ``(P,)`` int64 pixel rows and columns.
        face: ``(P,)`` int64 index of the nearest face.
        bary: ``(P, 3)`` float64 screen-space barycentrics of the pixel centre in that face.
        depth: ``(P,)`` float64 camera-space z, metres.
    """

    ys: np.ndarray
    xs: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    depth: np.ndarray


def _empty() -> Fragments:
    e = np.zeros(0, np.int64)
    return Fragments(e, e, e, np.zeros((0, 3)), np.zeros(0))


def rasterize(uv: np.ndarray, z: np.ndarray, faces: np.ndarray, width: int, height: int) -> Fragments:
    """Z-buffer rasterisation of projected triangles.

    Args:
        uv: ``(N, 2)`` float64 pixel coordinates of the vertices (x right, y down, pixel centres
            at half-integers).
        z: ``(N,)`` float64 camera-space depths of the vertices, metres (> 0 for used faces).
        faces: ``(F, 3)`` int vertex indices.
        width, height: image size in pixels.
    Returns:
        :class:`Fragments` of the covered pixels.
    """
    if len(faces) == 0:
        return _empty()
    p = uv[faces]                      # (F, 3, 2)
    x, y = p[..., 0], p[..., 1]
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    with np.errstate(invalid="ignore"):
        x0 = np.clip(np.ceil(x.min(1) - 0.5), 0, width - 1)
        x1 = np.clip(np.floor(x.max(1) - 0.5), -1, width - 1)
        y0 = np.clip(np.ceil(y.min(1) - 0.5), 0, height - 1)
        y1 = np.clip(np.floor(y.max(1) - 0.5), -1, height - 1)
        ok = (np.abs(area2) > 1e-12) & (x1 >= x0) & (y1 >= y0) & np.isfinite(area2)
    idx = np.nonzero(ok)[0]
    if len(idx) == 0:
        return _empty()
    # The buffers cover only the region the faces touch.
    rx0, ry0 = int(x0[idx].min()), int(y0[idx].min())
    rw, rh = int(x1[idx].max()) - rx0 + 1, int(y1[idx].max()) - ry0 + 1
    zbuf = np.full(rw * rh, np.inf)
    tbuf = np.full(rw * rh, -1, np.int64)
    wbuf = np.zeros((rw * rh, 2))
    # Edge functions w_i(s) = A_i sx + B_i sy + C_i (pixel coordinates), normalised by the signed
    # area, so w_i >= 0 inside for either winding; w_i is the barycentric of vertex i.
    X, Y = x[idx], y[idx]
    inv = 1.0 / area2[idx]
    A = np.empty((len(idx), 3))
    B = np.empty((len(idx), 3))
    C = np.empty((len(idx), 3))
    for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
        A[:, i] = (Y[:, j] - Y[:, k]) * inv
        B[:, i] = (X[:, k] - X[:, j]) * inv
        C[:, i] = (X[:, j] * Y[:, k] - X[:, k] * Y[:, j]) * inv
    iz = 1.0 / z[faces[idx]]           # (T, 3)
    # One entry per (face, pixel row of its box): the span of pixel centres inside all three
    # edges, so only covered pixels are ever generated.
    bh = (y1[idx] - y0[idx] + 1).astype(np.int64)
    rt = np.repeat(np.arange(len(idx)), bh)
    row = (np.arange(int(bh.sum()), dtype=np.int64) - np.repeat(np.cumsum(bh) - bh, bh)
           + y0[idx].astype(np.int64)[rt])
    sy = row + 0.5
    lo = x0[idx][rt]
    hi = x1[idx][rt]
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(3):
            a = A[rt, i]
            c = B[rt, i] * sy + C[rt, i]
            xb = -c / a                                   # where w_i = 0 on this row
            lo = np.where(a > 0, np.maximum(lo, np.ceil(xb - 0.5)), lo)
            hi = np.where(a < 0, np.minimum(hi, np.floor(xb - 0.5)), hi)
            hi = np.where((a == 0) & (c < 0), lo - 1, hi)
    n = np.maximum(hi - lo + 1, 0).astype(np.int64)
    keep = np.nonzero(n > 0)[0]
    rt, row, sy, lo, n = rt[keep], row[keep], sy[keep], lo[keep].astype(np.int64), n[keep]
    ends = np.cumsum(n)
    start = 0
    while start < len(n):
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + CHUNK, side="right")), start + 1)
        sl = slice(start, stop)
        cnt = n[sl]
        r = np.repeat(np.arange(start, stop), cnt)
        col = lo[r] + np.arange(int(cnt.sum()), dtype=np.int64) - np.repeat(ends[sl] - cnt - base, cnt)
        t = rt[r]
        sx = col + 0.5
        syr = sy[r]
        w0 = A[t, 0] * sx + B[t, 0] * syr + C[t, 0]
        w1 = A[t, 1] * sx + B[t, 1] * syr + C[t, 1]
        w2 = 1.0 - w0 - w1
        depth = 1.0 / (w0 * iz[t, 0] + w1 * iz[t, 1] + w2 * iz[t, 2])
        pix = (row[r] - ry0) * rw + (col - rx0)
        # Keep the minimum depth, then let this chunk's fragments that reached it write their face
        # and barycentrics (zbuf only decreases, so the last writer is the nearest).
        np.minimum.at(zbuf, pix, depth)
        win = depth == zbuf[pix]
        pw = pix[win]
        tbuf[pw] = idx[t[win]]
        wbuf[pw, 0] = w0[win]
        wbuf[pw, 1] = w1[win]
        start = stop
    cov = np.nonzero(tbuf >= 0)[0]
    w = wbuf[cov]
    ly, lx = np.divmod(cov, rw)
    return Fragments(ly + ry0, lx + rx0, tbuf[cov], np.concatenate([w, 1.0 - w.sum(1, keepdims=True)], axis=1),
                     zbuf[cov])


def _surface_linear(meshes, offs: np.ndarray, fm: np.ndarray, f: np.ndarray, pw: np.ndarray) -> np.ndarray:
    """Linear surface colour ``(P, 3)`` of each fragment: its mesh's texture, vertex colours or colour.

    ``fm`` is each fragment's mesh, ``f`` its face's (concatenated) vertices, ``pw`` the
    perspective-correct weights. Like OpenGL, vertex colours are interpolated linearised and
    textures bilinearly on their stored values, then linearised. Both are linearised with the
    2.2 power that the output is encoded with, so an unlit (``ambient=1``) textured mesh shows its
    texture unchanged (the sRGB curve would darken dark colours by up to 8 of 255).
    """
    base = _srgb_to_linear(np.array([m.color for m in meshes], np.float64))[fm]
    for i, m in enumerate(meshes):
        if m.texture is None and m.vertex_colors is None:
            continue
        sel = np.nonzero(fm == i)[0]
        fi, w = f[sel] - offs[i], pw[sel]
        if m.texture is not None:
            uv = np.einsum("pk,pkc->pc", w, m.uv.astype(np.float64)[fi])
            base[sel] = sample_texture(m.texture, uv).astype(np.float64) ** 2.2
        else:
            base[sel] = np.einsum("pk,pkc->pc", w, m.vertex_colors.astype(np.float64)[fi] ** 2.2)
    return base


class SoftwareRenderer(Renderer):
    """Numpy z-buffer renderer; stateless, so one instance can be shared and reused freely."""

    name = "software"

    def render(self, scene: RenderScene, *, labels: bool = False) -> RenderOutput:
        """Render ``scene`` (see :class:`~smplify.render.interface.Renderer`)."""
        cam = scene.camera
        W, H = cam.width, cam.height
        meshes = [m for m in scene.meshes if len(m.faces)]
        color = np.zeros((H, W, 3), np.float32)
        depth = np.zeros((H, W), np.float32)
        lab = np.full((H, W), -1, np.int16) if labels else None
        if not meshes:
            return RenderOutput(color, depth, np.zeros((H, W), bool), np.zeros((H, W), np.float32), lab)
        offs = np.cumsum([0] + [len(m.vertices) for m in meshes])
        V = np.concatenate([m.vertices for m in meshes]).astype(np.float64)
        N = np.concatenate([vertex_normals(m.vertices, m.faces) for m in meshes]).astype(np.float64)
        Fc = np.concatenate([m.faces.astype(np.int64) + o for m, o in zip(meshes, offs)])
        fmesh = np.concatenate([np.full(len(m.faces), i, np.int64) for i, m in enumerate(meshes)])
        front = (V[Fc, 2] > ZNEAR).all(1)
        Fc, fmesh = Fc[front], fmesh[front]
        z = V[:, 2]
        zs = np.where(z > ZNEAR, z, 1.0)
        uv = np.stack([cam.fx * V[:, 0] / zs + cam.cx, cam.fy * V[:, 1] / zs + cam.cy], axis=1)
        fr = rasterize(uv, z, Fc, W, H)
        mask = np.zeros((H, W), bool)
        if len(fr.face) == 0:
            return RenderOutput(color, depth, mask, mask.astype(np.float32), lab)
        ys, xs, t = fr.ys, fr.xs, fr.face
        mask[ys, xs] = True
        f = Fc[t]                                   # (P, 3)
        pw = fr.bary / z[f]                         # perspective-correct weights
        pw /= pw.sum(1, keepdims=True)
        n = np.einsum("pk,pkc->pc", pw, N[f])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        ray = np.stack([(xs + 0.5 - cam.cx) / cam.fx, (ys + 0.5 - cam.cy) / cam.fy, np.ones(len(xs))], 1)
        n = np.where(((n * ray).sum(1) > 0)[:, None], -n, n)   # light the side we see
        ndl = np.clip(n @ np.asarray(scene.light_dir, np.float64), 0.0, 1.0)
        a = float(scene.ambient)
        base = _surface_linear(meshes, offs, fmesh[t], f, pw)
        lin = base * (a + (1.0 - a) * ndl)[:, None]
        color[ys, xs] = np.clip(lin, 0.0, 1.0) ** (1.0 / 2.2)
        depth[ys, xs] = fr.depth
        if lab is not None:
            lab[ys, xs] = fmesh[t]
        return RenderOutput(color, depth, mask, mask.astype(np.float32), lab)
