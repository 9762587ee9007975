"""Appearance on the skier: texture round trip, extraction time and its split, glTF validation.

    python tests/benchmarks/bench_appearance.py [--sizes 256,512,1024,2048] [--repeats 5]
        [--cli 3] [--picture samples/results/skier_textured.jpg] [--validator DIR]

Fits ``samples/skier.jpg`` (COCO 000000000785) with the CLI, as a user runs it, then:

- round trip (``1024+m``: the annotation also given as the sampling mask): renders the textured body (and the vertex-coloured one) unlit with the fitted
  camera and prints the mean absolute colour error (of 255, RGB) against the photo inside the
  annotated person polygon (``../shared/data/images/coco/test_coco.json``) intersected with the
  rendered silhouette, per texture size and renderer;
- speed: median extraction time per image (depth pass + vertex colours + texture), its split,
  and the host's load average (the machine is shared: compare sizes within one run);
- ``--cli N``: whole CLI processes with and without ``--texture --vertex-colors``, interleaved N
  times, and their ratio;
- ``--validator DIR``: runs Khronos' glTF validator (``npm install gltf-validator`` in DIR) on
  the textured GLB;
- ``--picture``: writes the README picture (photo | textured side view | textured body turned).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SKIER = ROOT / "samples" / "skier.jpg"
COCO = ROOT.parent / "shared" / "data" / "images" / "coco" / "test_coco.json"


def coco_mask(shape) -> np.ndarray | None:
    if not COCO.exists():
        return None
    d = json.loads(COCO.read_text())
    anns = [a for a in d["annotations"] if a["image_id"] == 785 and not a.get("iscrowd")]
    m = np.zeros(shape[:2], np.uint8)
    for a in anns:
        for poly in a["segmentation"]:
            cv2.fillPoly(m, [np.round(np.asarray(poly).reshape(-1, 2)).astype(np.int32)], 1)
    return m.astype(bool)


def fit_with_cli(out: Path, extra=()) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "smplify.cli.main", str(SKIER), "--out", str(out), *extra],
                   check=True, capture_output=True, text=True)
    return time.perf_counter() - t


def roundtrip_error(img, mask, out) -> tuple[float, int]:
    m = mask & out.mask
    rgb = img[..., ::-1].astype(np.float32)
    return float(np.abs(out.color[m] * 255.0 - rgb[m]).mean()), int(m.sum())


def timed(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def split_times(img, verts, faces, cam, body, size, renderer, repeats):
    from smplify.appearance.body_uv import body_uv_layout
    from smplify.appearance.extract import _image_rgb
    from smplify.appearance.texture_map import extract_texture
    from smplify.appearance.vertex_colors import vertex_colors
    from smplify.appearance.visibility import depth_pass
    from smplify.render.scene import vertex_normals

    lay = body_uv_layout(body)
    rgb = _image_rgb(img, cam)
    dp = depth_pass(verts, faces, cam, renderer)
    n = vertex_normals(verts[0], faces)
    vc = vertex_colors(verts[0], faces, rgb, cam, 0, dp, normals=n)
    return {
        "depth pass": timed(lambda: depth_pass(verts, faces, cam, renderer), repeats),
        "vertex colours": timed(lambda: vertex_colors(verts[0], faces, rgb, cam, 0, dp, normals=n), repeats),
        "texture": timed(lambda: extract_texture(verts[0], n, lay, size, rgb, cam, 0, dp, vc.colors), repeats),
    }


def picture(path: Path, img, res, verts, body, app, renderer) -> None:
    """Photo crop | textured side view | the textured body turned to show its back, one strip."""
    from smplify.appearance.body_uv import body_uv_layout
    from smplify.render.scene import RenderScene, group_up
    from smplify.render.textured_views import SIDE_AMBIENT, render_textured_side, textured_mesh
    from smplify.render.views import SIDE_BACKGROUND, body_up_vectors, composite

    s = body_uv_layout(body).split()
    mesh = textured_mesh(verts[0], s.vertex, s.uv, s.faces, app.texture.image)
    up = group_up(body_up_vectors(res.people))
    side = render_textured_side([mesh], res.camera, None, up, renderer)
    c = verts[0].mean(0)
    R = cv2.Rodrigues(np.float64(up) * np.radians(150))[0]
    back = dataclasses_replace(mesh, (verts[0][s.vertex] - c) @ R.T + c)
    bg = np.empty_like(img)
    bg[:] = SIDE_BACKGROUND
    turned = composite(bg, renderer.render(RenderScene((back,), res.camera, ambient=SIDE_AMBIENT)), 1.0)
    ys, xs = np.nonzero(np.any(np.abs(turned.astype(int) - SIDE_BACKGROUND) > 3, axis=2))
    y0, y1 = max(0, ys.min() - 20), min(img.shape[0], ys.max() + 20)
    x0 = max(0, int(xs.mean()) - 150)
    strip = np.concatenate([img[:, 200:560], side[:, 140:500], turned[:, x0:x0 + 300]], axis=1)[y0:y1]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), strip, [cv2.IMWRITE_JPEG_QUALITY, 85])


def dataclasses_replace(mesh, vertices):
    import dataclasses

    return dataclasses.replace(mesh, vertices=vertices.astype(np.float32))


def size_row(img, mask, res, verts, faces, body, s, size, with_mask, renderers, repeats):
    """Print one table row (time, texture and vertex-colour round trips); returns the appearance."""
    from smplify.appearance.extract import extract_appearance
    from smplify.appearance.options import AppearanceOptions
    from smplify.render.scene import RenderScene, SceneMesh

    opts = AppearanceOptions(texture=True, vertex_colors=True, texture_size=size)
    ms = [mask] if with_mask else None
    run = lambda: extract_appearance(img, verts, faces, res.camera, body=body, options=opts,  # noqa: E731
                                     renderer=renderers[0], masks=ms)
    t = timed(run, repeats)
    app = run()[0]
    errs = []
    for r in renderers:
        out = r.render(RenderScene((SceneMesh(verts[0][s.vertex], s.faces, uv=s.uv, texture=app.texture.image),),
                                   res.camera, ambient=1.0))
        errs.append(roundtrip_error(img, mask if mask is not None else out.mask, out))
    vout = renderers[0].render(RenderScene((SceneMesh(verts[0], faces, vertex_colors=app.vertex.colors / 255.0),),
                                           res.camera, ambient=1.0))
    verr = roundtrip_error(img, mask if mask is not None else vout.mask, vout)[0]
    label = f"{size}+m" if with_mask else str(size)
    print(f"{label:>6} {t:>10.3f} {errs[0][0]:>12.2f} {errs[1][0]:>11.2f} {verr:>11.2f} {errs[0][1]:>7}")
    return app


def validate(glb: Path, folder: Path) -> None:
    js = ("const v=require('gltf-validator');const fs=require('fs');v.validateBytes(new Uint8Array("
          "fs.readFileSync(process.argv[1]))).then(r=>console.log(JSON.stringify(r.issues)))")
    outp = subprocess.run(["node", "-e", js, str(glb)], cwd=folder, capture_output=True, text=True)
    iss = json.loads(outp.stdout)
    print(f"gltf-validator: {iss['numErrors']} errors, {iss['numWarnings']} warnings, "
          f"{iss['numInfos']} infos, {iss['numHints']} hints")


def cli_ratio(tmp: Path, n: int) -> None:
    plain, flagged = [], []
    for k in range(n):
        plain.append(fit_with_cli(tmp / f"plain{k}"))
        flagged.append(fit_with_cli(tmp / f"tex{k}", ("--texture", "--vertex-colors")))
    mp, mf = statistics.median(plain), statistics.median(flagged)
    print(f"whole CLI, median of {n}: plain {mp:.2f} s, --texture --vertex-colors {mf:.2f} s "
          f"(x{mf / mp:.2f}, +{mf - mp:.2f} s); load average {os.getloadavg()[0]:.1f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="256,512,1024,2048")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cli", type=int, default=0, help="interleaved whole-CLI runs with and without the flags")
    ap.add_argument("--picture", type=Path)
    ap.add_argument("--validator", type=Path, help="folder holding node_modules/gltf-validator")
    a = ap.parse_args()
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    from smplify.appearance.body_uv import body_uv_layout
    from smplify.io.result_files import load_result
    from smplify.render.renderer import get_renderer

    tmp = Path(tempfile.mkdtemp(prefix="bench_appearance_"))
    t_fit = fit_with_cli(tmp / "fit")
    res, verts = load_result(tmp / "fit" / "skier")
    from smplify.body.registry import load_body_model

    body = load_body_model(res.body_model)
    faces = body.faces.numpy()
    img = cv2.imread(str(SKIER))
    mask = coco_mask(img.shape)
    print(f"skier fitted by the CLI in {t_fit:.2f} s; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("mask:", "COCO annotation" if mask is not None else "none (../shared missing): the rendered silhouette")
    r_auto, r_sw = get_renderer("auto"), get_renderer("software")
    s = body_uv_layout(body).split()
    print(f"{'size':>6} {'extract s':>10} {'texture err':>12} {'(software)':>11} {'vertex err':>11} {'pixels':>7}")
    last = None
    rows = [(int(x), False) for x in a.sizes.split(",")] + ([(1024, True)] if mask is not None else [])
    for size, with_mask in rows:
        app = size_row(img, mask, res, verts, faces, body, s, size, with_mask, (r_auto, r_sw), a.repeats)
        if size == 1024 and not with_mask:
            last = app
            split = split_times(img, verts, faces, res.camera, body, size, r_auto, a.repeats)
    if last is not None:
        print("split at 1024 (median s): " + ", ".join(f"{k} {v:.3f}" for k, v in split.items())
              + f"  [{r_auto.name}]")
    if a.validator and last is not None:
        from smplify.io.appearance_outputs import write_person_appearance

        files = write_person_appearance(tmp, 0, verts[0], faces, last, s)
        validate(files["person_0_textured.glb"], a.validator)
    if a.cli:
        cli_ratio(tmp, a.cli)
    if a.picture and last is not None:
        picture(a.picture, img, res, verts, body, last, r_auto)
        print(f"picture: {a.picture}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
