"""The silhouette term: fitted bodies against COCO's annotated person masks, with and without it.

    python tests/benchmarks/bench_silhouette.py [--coco] [--synthetic N [--dressed]] [--clothing]
        [--speed N] [--cli N] [--weights W,W] [--draw DIR] [--set PATH=VALUE ...]

- ``--coco`` (needs ``../shared``; evaluation-only photos, 14 annotated people): the bundled
  detector's people and masks (``masks="roi+selfie"``) fitted with the term and without it (its
  weights 0, same keypoints, same masks); per annotated person, the IoU of the fitted body's
  visible silhouette (all fitted people rendered together, the nearest wins) with the annotated
  polygon (people matched as in ``bench_masks.py``, by keypoint OKS; a person not detected counts
  0), the median over the 14, and the same for the masks themselves; ``--weights W,W`` adds
  fits with the term at other weights.
- ``--clothing``: with ``--coco`` / ``--synthetic``, each fit's clothing layer too
  (:mod:`smplify.fitting.clothing`, the body held): the clothed silhouette's IoU beside the
  body's (``NAME+clothing``), and the layer's seconds per person.
- ``--synthetic N``: N anny bodies of corpus poses with random shapes, rendered; their keypoints
  and rendered silhouettes fitted with and without the term: the IoU with the rendered
  silhouette, the mean vertex error (mm, after removing the translation) and PA-MPJPE;
  ``--dressed`` renders them wearing random smooth offsets of 1-4 cm (a garment the layer should find).
- ``--speed N``: the skier (``samples/skier.jpg``) fitted N times with the term, with its mask but
  the term off, and without a mask, interleaved, in one process: CPU seconds per fit, their
  ratios to no mask, and the split by stage.
- ``--cli N``: ``smplify fit samples/skier.jpg`` as a user runs it (a fresh process each): without
  a mask, with ``--mask auto --silhouette`` and with ``--mask auto`` (and with ``--clothing`` too,
  whose ``result.npz`` is compared with the term's), interleaved: the median wall times and their
  ratios to no mask.

``--draw DIR`` writes overlays of the COCO fits (never commit drawings of evaluation images; the
skier may be shown). Ratios within one run are the figures to compare: the host is shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT / ".." / "shared"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def without_term(cfg):
    """``cfg`` with the silhouette term's weight 0 in every stage."""
    from smplify.fitting.silhouette_rows import without_silhouette

    return without_silhouette(cfg)


def visible_silhouettes(body, result, vertices: list | None = None) -> list[np.ndarray | None]:
    """Per person of ``result``, the ``(H, W)`` bool pixels where their fitted body is the nearest
    surface (all fitted people rendered together), ``None`` for people not fitted; ``vertices``
    (per person ``(V, 3)`` or ``None``) replaces their bodies' meshes (the clothing layer's)."""
    from smplify.camera import project_points
    from smplify.render.software_renderer import rasterize

    cam = result.camera
    faces = body.faces.numpy()
    uvs, zs, fs, owner = [], [], [], []
    fitted = [p for p in result.people if p.ok]
    for i, p in enumerate(fitted):
        k = result.people.index(p)
        if vertices is not None and vertices[k] is not None:
            v = torch.as_tensor(vertices[k])
        else:
            with torch.no_grad():
                v = body(**{k: torch.as_tensor(x)[None] for k, x in p.params().items()}, vertices=True).vertices[0]
        uvs.append(project_points(v, cam.K_tensor()).double().numpy())
        zs.append(v[:, 2].double().numpy())
        fs.append(faces + i * len(v))
        owner.append(np.full(len(faces), i))
    out: list[np.ndarray | None] = [None] * len(result.people)
    if not fitted:
        return out
    frag = rasterize(np.concatenate(uvs), np.concatenate(zs), np.concatenate(fs), cam.width, cam.height)
    label = np.full((cam.height, cam.width), -1, np.int64)
    label[frag.ys, frag.xs] = np.concatenate(owner)[frag.face]
    j = 0
    for i, p in enumerate(result.people):
        if p.ok:
            out[i] = label == j
            j += 1
    return out


def iou(a: np.ndarray | None, b: np.ndarray) -> float:
    if a is None:
        return 0.0
    u = int((a | b).sum())
    return float((a & b).sum()) / u if u else 0.0


def coco(args, body, cfgs: dict) -> dict:
    """IoU per annotated person for each configuration of ``cfgs`` (name -> FitConfig)."""
    from bench_masks import match, polygon_mask

    from smplify.camera import resolve_camera
    from smplify.detectors.blazepose import BlazePoseDetector
    from smplify.fitting.fitter import fit_people

    folder = SHARED / "data" / "images" / "coco"
    d = json.loads((folder / "test_coco.json").read_text())
    det = BlazePoseDetector(num_threads=1, masks="roi+selfie")
    names = [n for c in cfgs for n in ((c, f"{c}+clothing") if args.clothing else (c,))]
    ious = {name: [] for name in ("mask", *names)}
    seconds: list[float] = []
    for im in d["images"]:
        img = cv2.imread(str(folder / im["file_name"]))
        H, W = img.shape[:2]
        anns = [a for a in d["annotations"] if a["image_id"] == im["id"]]
        gts = [polygon_mask(a["segmentation"], (H, W)) for a in anns]
        people = det.detect(img)
        m = match(people, anns, gts)
        cam = resolve_camera(W, H)[0]
        sils = {}
        for name, cfg in cfgs.items():
            res = fit_people(body, people, cam, cfg)
            sils[name] = visible_silhouettes(body, res)
            if args.clothing:
                layers = clothing_layers(body, res, seconds)
                sils[f"{name}+clothing"] = visible_silhouettes(
                    body, res, [None if c is None else c.vertices for c in layers])
                if args.draw is not None and name == "term":
                    draw(img, sils[f"{name}+clothing"], gts, args.draw / f"sil_{Path(im['file_name']).stem}_clothing.png",
                         [None if p.mask is None else p.mask.binary() for p in people])
            if args.draw is not None:
                draw(img, sils[name], gts, args.draw / f"sil_{Path(im['file_name']).stem}_{name}.png",
                     [None if p.mask is None else p.mask.binary() for p in people])
        for i in range(len(anns)):
            j = m.get(i)
            ious["mask"].append(0.0 if j is None or people[j].mask is None else people[j].mask.iou(gts[i]))
            for name in names:
                ious[name].append(0.0 if j is None else iou(sils[name][j], gts[i]))
                if args.detail and j is not None and sils[name][j] is not None:
                    s, g, mk = sils[name][j], gts[i], people[j].mask.binary()
                    print(f"  {im['id']} ann {i} {name:<8} IoU {iou(s, g):.2f}  vs mask {iou(s, mk):.2f}  "
                          f"fit/ann area {s.sum() / g.sum():.2f}  ann covered {(s & g).sum() / g.sum():.2f}  "
                          f"fit inside ann {(s & g).sum() / max(s.sum(), 1):.2f}  mask/ann area {mk.sum() / g.sum():.2f}")
    print(f"COCO: fitted silhouettes vs the annotated polygons, {len(ious['mask'])} people "
          f"(a person not detected counts 0)")
    if seconds:
        print(f"  clothing layer: {statistics.median(seconds):.2f} s per person (median wall, in-process, "
              f"{len(seconds)} layers)")
    for name, v in ious.items():
        print(f"  {name:<12} IoU median {np.median(v):.3f} mean {np.mean(v):.3f}  per person {np.round(v, 2).tolist()}")
    return ious


def draw(img: np.ndarray, sils: list, gts: list, path: Path, masks: list | None = None) -> None:
    """The fitted silhouettes tinted over the image, the annotated outlines in white, the
    detector's masks' outlines in yellow; twice the image's size."""
    out = img.copy()
    colours = [(255, 200, 0), (255, 0, 200), (60, 200, 60), (0, 0, 255), (255, 120, 0)]
    for i, s in enumerate(sils):
        if s is not None:
            out[s] = (0.45 * out[s] + 0.55 * np.array(colours[i % len(colours)])).astype(np.uint8)
    for g in gts:
        contours, _ = cv2.findContours(g.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out, contours, -1, (255, 255, 255), 1)
    for m in masks or []:
        if m is not None:
            contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(out, contours, -1, (0, 230, 255), 1)
    out = cv2.resize(out, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), out)


def clothing_layers(body, result, seconds: list | None = None) -> list:
    """Per person of ``result``, their clothing layer fitted to their mask (or ``None``); each
    layer's wall seconds appended to ``seconds``."""
    from smplify.fitting.clothing import clothe_people

    layers = clothe_people(body, result)
    if seconds is not None:
        seconds.extend(c.seconds for c in layers if c is not None)
    return layers


def dressed_offsets(body, rng) -> torch.Tensor:
    """``(1, V, 3)`` rest-pose offsets of a random garment: 1-4 cm along the rest normals, smooth
    (neighbour-averaged noise), held on the hands and the face as the layer holds them."""
    from smplify.fitting.clothing import _graph, _normals, held_weights
    from smplify.fitting.offset_terms import sparse_product

    _, S, _ = _graph(body)
    d = torch.as_tensor(rng.uniform(0.0, 1.0, (body.num_vertices, 1)), dtype=torch.float32)
    for _ in range(40):
        d = sparse_product(S, d)
    d = (d - d.min()) / (d.max() - d.min()).clamp_min(1e-6)
    d = (0.01 + 0.03 * d[:, 0]) * (held_weights(body) == 1.0)
    with torch.no_grad():
        rest = body(**body.zero_params(1), vertices=True).vertices
    return (d[:, None] * _normals(rest, body.faces)[0])[None]


def synthetic(args, body, cfg_on, cfg_off) -> None:
    """Rendered bodies of known pose and shape: their keypoints and silhouettes fitted."""
    import bench_fit_synthetic as syn

    from smplify.fitting.fitter import fit_people
    from smplify.keypoints import Keypoints2D, PersonMask
    from smplify.render.software_renderer import rasterize

    sc = syn.make_scenes(body, args.synthetic, 7)
    faces = body.faces.numpy()
    stats = {"term": [], "no term": []}
    for i, cam in enumerate(sc["cams"]):
        truth = {k: sc[k][i:i + 1] for k in ("pose", "shape", "global_orient", "transl")}
        dressed = dressed_offsets(body, np.random.default_rng(i)) if args.dressed else None
        with torch.no_grad():
            v_true = body(**truth, vertices=True, rest_offsets=dressed).vertices[0].numpy()
        uv = v_true[:, :2] / v_true[:, 2:] * [cam.fx, cam.fy] + [cam.cx, cam.cy]
        frag = rasterize(uv.astype(np.float64), v_true[:, 2].astype(np.float64), faces, cam.width, cam.height)
        sil = np.zeros((cam.height, cam.width), bool)
        sil[frag.ys, frag.xs] = True
        kp = Keypoints2D("coco17_feet", sc["xy"][i], np.ones(23, np.float32)).with_mask(PersonMask.from_full(sil))
        for name, cfg in (("term", cfg_on), ("no term", cfg_off)):
            res = fit_people(body, [kp], cam, cfg)
            p = res.people[0]
            with torch.no_grad():
                out = body(**{k: torch.as_tensor(x)[None] for k, x in p.params().items()}, vertices=True,
                           layout="coco17_feet")
            fit3d, v = out.keypoints[0].numpy(), out.vertices[0].numpy()
            pa = np.linalg.norm(syn.procrustes(fit3d, sc["xyz"][i]) - sc["xyz"][i], axis=-1).mean() * 1000
            v = v - v.mean(0) + v_true.mean(0)
            stats[name].append((iou(visible_silhouettes(body, res)[0], sil), pa,
                                np.linalg.norm(v - v_true, axis=-1).mean() * 1000))
            if args.clothing:
                layer = clothing_layers(body, res)[0]
                vc = layer.vertices - layer.vertices.mean(0) + v_true.mean(0)
                stats.setdefault(f"{name}+clothing", []).append(
                    (iou(visible_silhouettes(body, res, [layer.vertices])[0], sil), pa,
                     np.linalg.norm(vc - v_true, axis=-1).mean() * 1000))
    print(f"synthetic: {args.synthetic} rendered anny bodies (corpus test poses, sampled shapes"
          f"{', dressed: 1-4 cm smooth offsets' if args.dressed else ''}), their coco17_feet keypoints and "
          f"rendered silhouettes")
    for name, v in stats.items():
        a = np.asarray(v)
        print(f"  {name:<8} IoU median {np.median(a[:, 0]):.3f}  PA-MPJPE mean {a[:, 1].mean():.1f} mm  "
              f"vertex error (centred) mean {a[:, 2].mean():.1f} mm")


def speed(args, body, cfg_on, cfg_off) -> None:
    """The skier fitted with and without the term, interleaved."""
    from smplify.camera import resolve_camera
    from smplify.detectors.blazepose import BlazePoseDetector
    from smplify.fitting.fitter import fit_people
    from smplify.util.images import read_image

    img = read_image(ROOT / "samples" / "skier.jpg")
    people = BlazePoseDetector(num_threads=1, masks="roi+selfie").detect(img)[:1]
    cam = resolve_camera(img.shape[1], img.shape[0])[0]
    bare = [p.with_mask(None) for p in people]
    variants = {"term": (people, cfg_on), "no term": (people, cfg_off), "no mask": (bare, cfg_on)}
    for ps, c in variants.values():
        fit_people(body, ps, cam, c)  # warm-up
    runs = {name: [] for name in variants}
    for _ in range(args.speed):
        for name, (ps, c) in variants.items():
            t0, c0 = time.perf_counter(), time.process_time()
            r = fit_people(body, ps, cam, c)
            t = dict(r.timings)
            t["wall"], t["cpu"] = time.perf_counter() - t0, time.process_time() - c0
            runs[name].append(t)
    print(f"speed: the skier, {args.speed} interleaved rounds, 1 thread (CPU s per fit, median; ratio: median "
          f"of the rounds' ratios to no mask):")
    for name, rs in runs.items():
        ratio = statistics.median(a["cpu"] / b["cpu"] for a, b in zip(rs, runs["no mask"]))
        print(f"  {name:<8} {statistics.median(r['cpu'] for r in rs):.3f} s  x{ratio:.3f}")
    for name, rs in runs.items():
        keys = [k for k in rs[0] if k not in ("total", "outputs")]
        split = ", ".join(f"{k} {statistics.median(r.get(k, 0.0) for r in rs):.3f}" for k in keys)
        print(f"  {name:<8} {split}")


def cli(args) -> None:
    """``smplify fit samples/skier.jpg`` in fresh processes: without a mask, with ``--mask auto
    --silhouette`` and with ``--mask auto`` (the term off), interleaved."""
    exe = [str(Path(sys.executable).with_name("smplify")), "fit", str(ROOT / "samples" / "skier.jpg")]
    runs = {"no mask": [], "mask, term": ["--mask", "auto", "--silhouette"], "mask, no term": ["--mask", "auto"]}
    if args.clothing:
        runs["term, clothing"] = ["--mask", "auto", "--silhouette", "--clothing"]
    times = {name: [] for name in runs}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.cli + 1):
            for name, extra in runs.items():
                t0 = time.perf_counter()
                subprocess.run(exe + ["--out", f"{tmp}/{k}{len(extra)}"] + extra, check=True, capture_output=True)
                if k:  # the first round warms the disk caches
                    times[name].append(time.perf_counter() - t0)
        if args.clothing:  # the layer holds the body: the body result is the same file's numbers
            a, b = (np.load(f"{tmp}/{args.cli}{n}/skier/result.npz") for n in (3, 4))
            same = all(np.array_equal(a[key], b[key]) for key in a.files)
            print(f"  result.npz with --clothing identical to without: {same}")
    base = statistics.median(times["no mask"])
    print(f"CLI: smplify fit skier.jpg, {args.cli} interleaved rounds of fresh processes (median wall s):")
    for name, ts in times.items():
        print(f"  {name:<14} {statistics.median(ts):.2f} s  (x{statistics.median(ts) / base:.3f} of no mask)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--coco", action="store_true")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N")
    ap.add_argument("--speed", type=int, default=0, metavar="N")
    ap.add_argument("--cli", type=int, default=0, metavar="N")
    ap.add_argument("--weights", type=lambda t: [float(v) for v in t.split(",")], default=[], metavar="W,W",
                    help="with --coco: also fit with the term at these weights (in the stages that weight it)")
    ap.add_argument("--draw", type=Path, default=None)
    ap.add_argument("--detail", action="store_true", help="with --coco: per person, the fit against the mask and the annotation")
    ap.add_argument("--clothing", action="store_true",
                    help="with --coco / --synthetic: also the clothing layer fitted on each fit (smplify.fitting.clothing)")
    ap.add_argument("--dressed", action="store_true",
                    help="with --synthetic: the rendered bodies wear random smooth offsets (a garment)")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from smplify.body.registry import load_body_model
    from smplify.fitting.config import FitConfig, apply_overrides

    body = load_body_model("anny")
    from smplify.fitting.silhouette_rows import with_silhouette

    cfg_on = apply_overrides(with_silhouette(FitConfig()), args.set)
    cfg_off = without_term(cfg_on)
    if args.coco:
        if not (SHARED / "data" / "images" / "coco" / "test_coco.json").is_file():
            print("skipped --coco: ../shared not found")
        else:
            cfgs = {"term": cfg_on, "no term": cfg_off}
            for w in args.weights:
                cfgs[f"w={w:g}"] = cfg_on.replace(silhouette_stages=tuple(
                    st.with_weights(silhouette=w) for st in cfg_on.silhouette_stages))
            coco(args, body, cfgs)
    if args.synthetic:
        synthetic(args, body, cfg_on, cfg_off)
    if args.speed:
        speed(args, body, cfg_on, cfg_off)
    if args.cli:
        cli(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
