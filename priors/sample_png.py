"""Render grids of posed bodies to PNG: prior samples and retargeted corpus frames.

``python -m smplify.priors.sample_png {gmm,vae,corpus} OUT.png [--n 16] [--seed 0]`` renders
GMM samples, VAE decodes of ``z ~ N(0, I)``, or retargeted test-split corpus frames on the anny
mesh (default shape, root orientation dropped: every body stands upright facing the camera).
Offscreen pyrender on the platform :func:`smplify.render.gl_backend.choose_gl_platform` picks
(EGL or OSMesa); each tile shows the body from the front (the body's left on the image's right)
and, in a second row, from its left side.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

__all__ = ["render_grid", "pose_vertices", "main"]


def pose_vertices(body, pose: torch.Tensor, global_orient: torch.Tensor | None = None) -> np.ndarray:
    """``(B, V, 3)`` model-frame vertices of ``pose (B, J-1, 3)`` at the default shape."""
    b = pose.shape[0]
    params = body.zero_params(b)
    go = params["global_orient"] if global_orient is None else global_orient.float()
    with torch.no_grad():
        out = body(pose.float(), params["shape"], go, params["transl"], vertices=True)
    return out.vertices.cpu().numpy()


def _rot_y(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def render_grid(vertices: np.ndarray, faces: np.ndarray, path: str | Path, *, ncols: int = 8,
                tile: int = 200, views: tuple[float, ...] = (0.0, 90.0),
                labels: list[str] | None = None) -> Path:
    """Render ``(N, V, 3)`` model-frame meshes in a grid (one row block per view) to ``path``.

    ``views`` are camera azimuths in degrees about ``+y``: 0 looks at the body's front (camera on
    ``+z``), 90 at its left side (camera on ``+x``). Written atomically.

    Raises:
        RenderError: no offscreen OpenGL platform works here.
    """
    from smplify.errors import RenderError
    from smplify.util.atomic import atomic_path
    from smplify.render.gl_backend import choose_gl_platform, last_failure

    if choose_gl_platform() is None:  # sets PYOPENGL_PLATFORM before pyrender imports OpenGL
        raise RenderError(f"cannot render {path}: no OpenGL platform works here ({last_failure()})")
    import cv2
    import pyrender
    import trimesh

    n = len(vertices)
    nrows = (n + ncols - 1) // ncols
    img = np.full((nrows * len(views) * tile, ncols * tile, 3), 255, np.uint8)
    r = pyrender.OffscreenRenderer(tile, tile)
    ext = max(float(np.max(v.max(0) - v.min(0))) for v in vertices) * 0.55
    try:
        for vi, az in enumerate(views):
            for i, v in enumerate(vertices):
                c = 0.5 * (v.max(0) + v.min(0))
                R = _rot_y(-az)  # rotate the body instead of the camera
                mesh = trimesh.Trimesh((v - c) @ R.T, faces, process=False)
                scene = pyrender.Scene(bg_color=[1.0, 1.0, 1.0, 1.0], ambient_light=[0.3] * 3)
                mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=[0.7, 0.75, 0.85, 1.0])
                scene.add(pyrender.Mesh.from_trimesh(mesh, material=mat, smooth=False))
                cam_pose = np.eye(4)
                cam_pose[2, 3] = 5.0
                scene.add(pyrender.OrthographicCamera(xmag=ext, ymag=ext, znear=0.1, zfar=20),
                          pose=cam_pose)
                light = np.eye(4)
                light[:3, :3] = _rot_y(20) @ np.array([[1, 0, 0], [0, np.cos(-0.5), -np.sin(-0.5)],
                                                       [0, np.sin(-0.5), np.cos(-0.5)]])
                scene.add(pyrender.DirectionalLight(intensity=4.0), pose=light)
                color, _ = r.render(scene)
                row, col = (vi * nrows + i // ncols), i % ncols
                t = color.copy()
                if labels is not None and vi == 0:
                    cv2.putText(t, labels[i][:22], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                                (0, 0, 0), 1, cv2.LINE_AA)
                if i == 0:
                    cv2.putText(t, "front" if az == 0 else f"az {az:.0f}", (4, tile - 6),
                                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (200, 0, 0), 1, cv2.LINE_AA)
                img[row * tile:(row + 1) * tile, col * tile:(col + 1) * tile] = t
    finally:
        r.delete()
    path = Path(path)
    with atomic_path(path) as tmp:
        cv2.imwrite(str(tmp), img[:, :, ::-1])
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m smplify.priors.sample_png", description=__doc__)
    ap.add_argument("what", choices=("gmm", "vae", "corpus"))
    ap.add_argument("out")
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    from smplify.body.registry import load_body_model

    body = load_body_model("anny")
    g = torch.Generator().manual_seed(args.seed)
    labels = None
    if args.what == "corpus":
        from smplify.priors.corpus import load_corpus

        pose = load_corpus("test")
        idx = torch.randperm(len(pose), generator=g)[: args.n].numpy()
        pose = torch.from_numpy(pose[idx])
    else:
        from smplify.priors import load_pose_prior

        prior = load_pose_prior(args.what, body_model_name="anny")
        with torch.no_grad():
            pose = prior.sample(args.n, generator=g)
    verts = pose_vertices(body, pose)
    render_grid(verts, body.faces.cpu().numpy(), args.out, labels=labels)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
