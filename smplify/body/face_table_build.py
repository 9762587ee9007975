"""Build the face correspondence table shipped as ``smplify/body/data/anny_face_v1.npz``.

``python -m smplify.body.face_table_build --tflite PATH/face_landmark.tflite`` (a developer tool;
it needs ``ai-edge-litert`` to run the model, and is run once: the table is shipped).

How: anny's rest head (default shape) is drawn by a small z-buffer rasteriser of our own
(Lambert shading, skin, and anny's own segments for the eyes and the mouth) facing the camera
and turned 20 degrees left and right (orthographic views); mediapipe's ``face_landmark`` model
(``mediapipe/modules/face_landmark`` in the mediapipe 0.10.21 wheel, Apache-2.0) gives its 468
points on each picture. Each point is triangulated from the three views (least squares) and
put on the skin: where the frontal view's ray through it meets the skin when that is within
12 mm of the triangulated point, else the skin point nearest it (points seen edge-on, such as
the face's outline, and points seen through the eye and mouth openings). The stored
``consistency_px`` is, per view, the median distance (pixels of the 192-pixel picture, the face
about 130 pixels wide) between mediapipe's points and the table's points drawn into that view.
The 68 COCO-WholeBody / 300-W points are then placed along mediapipe's contours
(:data:`smplify.body.anny_face_table.FACE68_CHAINS`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

SIZE = 192          # the landmark model's input
SCALE = 4           # the triangle-id buffer's resolution over the picture's
CROP_M = 0.25       # metres of the face plane across the picture
YAWS = (0.0, 20.0, -20.0)


__all__ = ["build"]


def _rasterise(P: np.ndarray, z: np.ndarray, faces: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-triangle id ``(size, size)`` (-1 background) and depth of projected vertices
    ``P (V, 2)`` pixels, ``z (V,)`` depth (smaller is nearer)."""
    ids = np.full((size, size), -1, np.int64)
    depth = np.full((size, size), np.inf)
    for t, (a, b, c) in enumerate(faces):
        tri = P[[a, b, c]]
        x0, y0 = np.floor(tri.min(0)).astype(int)
        x1, y1 = np.ceil(tri.max(0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, size - 1), min(y1, size - 1)
        if x1 < x0 or y1 < y0:
            continue
        ys, xs = np.mgrid[y0:y1 + 1, x0:x1 + 1]
        bc = _barycentric(tri, np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1))
        inside = (bc >= -1e-9).all(1)
        if not inside.any():
            continue
        zz = bc[inside] @ z[[a, b, c]]
        yy, xx = ys.ravel()[inside], xs.ravel()[inside]
        near = zz < depth[yy, xx]
        depth[yy[near], xx[near]] = zz[near]
        ids[yy[near], xx[near]] = t
    return ids, depth


def _barycentric(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Barycentric weights ``(N, 3)`` of 2D points ``p (N, 2)`` in triangle ``tri (3, 2)``."""
    T = np.array([tri[0] - tri[2], tri[1] - tri[2]]).T
    det = np.linalg.det(T)
    if abs(det) < 1e-12:
        return np.full((len(p), 3), -1.0)
    l12 = np.linalg.solve(T, (p - tri[2]).T).T
    return np.column_stack([l12, 1 - l12.sum(1)])


def _view(X: np.ndarray, centre: np.ndarray, yaw_deg: float, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(V, 2)`` and depth ``(V,)`` of model-frame points seen from the front (camera on
    +z looking back, OpenCV axes: x_c = x, y_c = -y), the head turned by ``yaw_deg`` about +y."""
    a = np.radians(yaw_deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Y = (X - centre) @ R.T
    px = (Y[:, 0] / CROP_M + 0.5) * size
    py = (-Y[:, 1] / CROP_M + 0.5) * size
    return np.stack([px, py], 1), -Y[:, 2]


def _face_colours(keep: np.ndarray) -> np.ndarray:
    """``(F, 3)`` colours of the kept triangles: skin, and anny's own segmentation of the eyes
    (white back, dark front) and the mouth cavity (dark red)."""
    from anny.face_segmentation import get_face_segmentation_mask
    from smplify.body import anny_cache as ac

    _, model = ac._load_anny(False)
    col = np.tile(np.array([214.0, 165.0, 140.0]), (len(keep), 1))
    for labels, c in ((["eye_back.L", "eye_back.R"], (235, 235, 235)),
                      (["eye_front.L", "eye_front.R"], (55, 40, 30)), (["mouth_cavity"], (90, 30, 35))):
        col[get_face_segmentation_mask(model, labels).cpu().numpy()] = c
    return col[keep]


def _shade(ids, faces, X, centre, yaw, col) -> np.ndarray:
    """An RGB picture: Lambert shading of each triangle's colour under a light near the camera."""
    a = np.radians(yaw)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Y = (X - centre) @ R.T
    n = np.cross(Y[faces[:, 1]] - Y[faces[:, 0]], Y[faces[:, 2]] - Y[faces[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    light = np.array([0.25, 0.35, 1.0])
    light /= np.linalg.norm(light)
    lam = 0.35 + 0.65 * np.abs(n @ light)
    fc = col * lam[:, None]
    img = np.full(ids.shape + (3,), 90.0)
    m = ids >= 0
    img[m] = fc[ids[m]]
    return np.clip(img, 0, 255).astype(np.uint8)


def _landmarks(interp, img: np.ndarray) -> tuple[np.ndarray, float]:
    """mediapipe's 468 points ``(468, 2)`` in the picture's pixels and its face score."""
    inp = interp.get_input_details()[0]
    interp.set_tensor(inp["index"], (img.astype(np.float32) / 255.0)[None])
    interp.invoke()
    outs = {o["name"]: interp.get_tensor(o["index"]) for o in interp.get_output_details()}
    lm = next(v for v in outs.values() if v.size == 1404).reshape(468, 3)
    score = next(v for v in outs.values() if v.size == 1).item()
    return lm[:, :2] * (img.shape[0] / SIZE), float(1 / (1 + np.exp(-score)))


def build(tflite: Path, out: Path, png_dir: Path | None = None) -> dict:
    from ai_edge_litert.interpreter import Interpreter
    from smplify.body.anny_face_table import derive_face68
    from smplify.body.anny_model import AnnyBody

    body = AnnyBody(verbose=False)
    X = body.template.double().numpy()
    faces_all = body.faces.numpy()
    part = body.vertex_part.numpy()
    head = np.isin(part, [body.part_names.index("head"), body.part_names.index("neck")])
    keep = head[faces_all].all(1)
    faces = faces_all[keep]
    nose = body.rest_joints(body.shape_default[None])[0, body.joint_index("Head")].numpy()
    centre = np.array([0.0, nose[1] + 0.02, 0.0])
    col = _face_colours(keep)
    interp = Interpreter(model_path=str(tflite))
    interp.allocate_tensors()
    scores, lms = [], []
    for yaw in YAWS:
        P, z = _view(X, centre, yaw, SIZE)
        ids, _ = _rasterise(P * SCALE, z, faces, SIZE * SCALE)
        img_hi = _shade(ids, faces, X, centre, yaw, col)
        img = img_hi.reshape(SIZE, SCALE, SIZE, SCALE, 3).mean((1, 3)).astype(np.uint8)
        lm, score = _landmarks(interp, img)
        if png_dir is not None:
            _save_png(png_dir / f"face_table_yaw{int(yaw):+d}.png", img_hi, lm * SCALE)
        scores.append(score)
        lms.append(lm)
    skin = faces_all[keep & ~_segments(["eye_back.L", "eye_back.R", "eye_front.L", "eye_front.R", "eye_cavity.L",
                                         "eye_cavity.R", "mouth_cavity", "tongue"])]
    tri, bary = _place(lms, _triangulate(lms, centre), X, skin, centre)
    vidx = skin[tri]
    err = _consistency(vidx, bary, X, centre, lms)
    rows68 = derive_face68(vidx, bary, X)
    data = {"mp468_vertices": vidx.astype(np.int64), "mp468_weights": bary.astype(np.float64),
            "face68_vertices": rows68[0], "face68_weights": rows68[1],
            "view_yaw_deg": np.array(YAWS), "face_score": np.array(scores),
            "consistency_px": err, "crop_m": np.array(CROP_M), "picture_px": np.array(SIZE)}
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **data)
    return data


def _triangulate(lms, centre) -> np.ndarray:
    """``(468, 3)`` model-frame points whose drawings best match mediapipe's points in every view
    (least squares; the views are orthographic, so each is linear in the point)."""
    rows, rhs = [], []
    for yaw, lm in zip(YAWS, lms):
        a = np.radians(yaw)
        R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        k = SIZE / CROP_M
        rows += [k * R[0], -k * R[1]]
        rhs += [lm[:, 0] - SIZE / 2 + k * R[0] @ centre, lm[:, 1] - SIZE / 2 - k * R[1] @ centre]
    A = np.stack(rows)                                       # (2 views, 3)
    return np.linalg.lstsq(A, np.stack(rhs), rcond=None)[0].T


def _place(lms, T: np.ndarray, X: np.ndarray, skin: np.ndarray, centre) -> tuple[np.ndarray, np.ndarray]:
    """Each point on the skin: where the frontal view's ray through mediapipe's point meets the
    skin, when that is within 12 mm of the triangulated point ``T (468, 3)`` (the frontal
    drawing is the sharpest); else the skin point nearest ``T`` (points seen edge-on, or through
    the eye and mouth openings)."""
    P, z = _view(X, centre, 0.0, SIZE * SCALE)
    ids, _ = _rasterise(P, z, skin, SIZE * SCALE)
    tri, bary = _snap(T, X, skin)
    for i, p in enumerate(lms[0] * SCALE):
        t = ids[int(np.clip(p[1], 0, ids.shape[0] - 1)), int(np.clip(p[0], 0, ids.shape[1] - 1))]
        if t < 0:
            continue
        bc = np.clip(_barycentric(P[skin[t]], p[None])[0], 0, None)
        bc /= bc.sum()
        if np.linalg.norm(bc @ X[skin[t]] - T[i]) < 0.012:
            tri[i], bary[i] = t, bc
    return tri, bary


def _segments(labels: list[str]) -> np.ndarray:
    """``(F,)`` bool: the triangles of anny's texture segments ``labels``."""
    from anny.face_segmentation import get_face_segmentation_mask
    from smplify.body import anny_cache as ac

    _, model = ac._load_anny(False)
    return get_face_segmentation_mask(model, labels).cpu().numpy()


def _snap(points: np.ndarray, X: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangle and barycentric weights of the surface point nearest each point (trimesh)."""
    import trimesh

    mean = points
    from scipy.spatial import cKDTree

    T = X[faces]
    _, near = cKDTree(T.mean(1)).query(mean, k=32)                 # candidate triangles
    cand = trimesh.triangles.closest_point(T[near.ravel()], np.repeat(mean, near.shape[1], 0))
    d = np.linalg.norm(cand - np.repeat(mean, near.shape[1], 0), axis=1).reshape(near.shape)
    best = d.argmin(1)
    tri = near[np.arange(len(mean)), best]
    on = cand.reshape(len(mean), -1, 3)[np.arange(len(mean)), best]
    bary = trimesh.triangles.points_to_barycentric(T[tri], on)
    bary = np.clip(bary, 0, None)
    return tri, bary / bary.sum(1, keepdims=True)


def _consistency(vidx, bary, X, centre, lms) -> np.ndarray:
    """Per view, the median distance (pixels of the 192-pixel picture) between mediapipe's points
    and the table's surface points drawn into that view."""
    S = (X[vidx] * bary[..., None]).sum(1)
    return np.array([np.median(np.linalg.norm(_view(S, centre, yaw, SIZE)[0] - lm, axis=1))
                     for yaw, lm in zip(YAWS, lms)])


def _save_png(path: Path, img: np.ndarray, pts: np.ndarray) -> None:
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    for x, y in pts:
        d.ellipse([x - 2, y - 2, x + 2, y + 2], fill=(0, 255, 0))
    path.parent.mkdir(parents=True, exist_ok=True)
    im.save(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tflite", type=Path, required=True, help="mediapipe's face_landmark.tflite")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "data" / "anny_face_v1.npz")
    ap.add_argument("--png", type=Path, default=None, help="also draw the views with the points here")
    a = ap.parse_args(argv)
    d = build(a.tflite, a.out, a.png)
    print(f"wrote {a.out}: face scores {np.round(d['face_score'], 3).tolist()}, "
          f"consistency {np.round(d['consistency_px'], 2).tolist()} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
