"""Render time of a 1080x1920 overlay of one anny mesh, OpenGL (pyrender) vs software.

    python tests/benchmarks/bench_render.py [--width 1080 --height 1920 --repeats 5]

Prints, per renderer: the GL platform, the median / best time of ``render_overlay`` (render +
compositing) and of the bare ``render`` call, and the silhouette IoU and depth-order agreement
of the two renderers on the same mesh and camera.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np


def anny_rest_mesh():
    import torch

    from smplify.body.registry import load_body_model

    body = load_body_model("anny")
    p = body.zero_params(1)
    p["global_orient"] = torch.tensor([[math.pi, 0.0, 0.0]])  # model +y up -> camera -y
    p["transl"] = torch.tensor([[0.0, 0.0, 3.0]])
    with torch.no_grad():
        v = body(**p, vertices=True).vertices[0].numpy()
    return v, body.faces.numpy()


def timed(fn, repeats):
    fn()  # warm-up (GL context, buffers)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), min(ts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=1080)
    ap.add_argument("--height", type=int, default=1920)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()

    from smplify.camera import Camera
    from smplify.io.options import OutputOptions
    from smplify.render import gl_backend
    from smplify.render.renderer import get_renderer
    from smplify.render.scene import RenderScene, SceneMesh
    from smplify.render.views import render_overlay

    v, f = anny_rest_mesh()
    cam = Camera.from_fov(a.width, a.height)
    img = np.full((a.height, a.width, 3), 110, np.uint8)
    meshes = [SceneMesh(v, f, (0.35, 0.66, 0.9))]
    scene = RenderScene(tuple(meshes), cam)
    print(f"anny mesh: {len(v)} vertices, {len(f)} faces; image {a.width}x{a.height}; "
          f"torch threads n/a, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    t = time.perf_counter()
    platform = gl_backend.choose_gl_platform()
    print(f"GL platform probe: {platform or 'none'} in {time.perf_counter() - t:.2f} s"
          + ("" if platform else f" ({gl_backend.last_failure()})"))
    outs = {}
    for kind in ("pyrender", "software"):
        if kind == "pyrender" and platform is None:
            print("pyrender: skipped, no OpenGL platform works here")
            continue
        r = get_renderer(kind)
        opts = OutputOptions(renderer=kind)
        med, best = timed(lambda: render_overlay(img, meshes, cam, opts, renderer=r), a.repeats)
        rmed, rbest = timed(lambda: r.render(scene), a.repeats)
        outs[kind] = r.render(scene, labels=True)
        label = f"pyrender ({platform})" if kind == "pyrender" else "software (numpy)"
        print(f"{label:22s} overlay {med * 1000:7.0f} ms median, {best * 1000:7.0f} ms best;  "
              f"render alone {rmed * 1000:7.0f} ms median")
    if len(outs) == 2:
        s, g = outs["software"], outs["pyrender"]
        iou = (s.mask & g.mask).sum() / (s.mask | g.mask).sum()
        both = s.mask & g.mask
        dz = np.abs(s.depth[both] - g.depth[both])
        print(f"software vs pyrender: silhouette IoU {iou:.4f}, depth |dz| median {np.median(dz) * 1000:.3f} mm, "
              f"p99 {np.percentile(dz, 99) * 1000:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))
    sys.exit(main())
