"""Draw anny in a few poses with its COCO-17 + feet keypoints (left blue, right red) to a PNG.

    python tests/benchmarks/plot_anny_poses.py [OUT.png]   (default /work/notes/anny_poses.png)

Panels: rest (front), arms raised (front), a step (front and seen from the body's left),
sitting (from the left), and the part segmentation (front). Front views look at the body's
front, so the body's left is on the image's right. A painter's-algorithm triangle fill, no GL.
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import torch

from smplify.body import load_body_model
from smplify.keypoints.layouts import get_layout

LEFT, RIGHT, MID = (255, 90, 0), (0, 0, 255), (0, 170, 0)  # BGR


def pose_of(model, **rot) -> torch.Tensor:
    pose = torch.zeros(1, model.num_pose_joints, 3)
    for name, aa in rot.items():
        pose[0, model.joint_index(name) - 1] = torch.tensor(aa)
    return pose


def poses(model) -> dict[str, torch.Tensor]:
    return {
        "rest": pose_of(model),
        "arms raised": pose_of(model, LeftArm=(0, 0, 2.0), RightArm=(0, 0, -2.0),
                               LeftForeArm=(0, 0, 0.3), RightForeArm=(0, 0, -0.3)),
        "step": pose_of(model, LeftUpLeg=(-0.6, 0, 0), LeftLeg=(0.7, 0, 0), RightUpLeg=(0.35, 0, 0),
                        RightLeg=(0.3, 0, 0), LeftArm=(0.5, 0, 0), RightArm=(-0.5, 0, 0)),
        "sitting": pose_of(model, LeftUpLeg=(-1.5, 0, 0), RightUpLeg=(-1.5, 0, 0), LeftLeg=(1.5, 0, 0),
                           RightLeg=(1.5, 0, 0), LeftArm=(-0.8, 0, 0.3), RightArm=(-0.8, 0, -0.3)),
    }


def project(X: np.ndarray, view: str, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Model frame -> pixels and depth. front: camera on +z looking back; left: camera on +x."""
    if view == "front":  # camera on +z looking along -z, up +y: its right is +x
        u, v, d = X[:, 0], -X[:, 1], -X[:, 2]
    else:  # camera on +x looking along -x: its right is -z
        u, v, d = -X[:, 2], -X[:, 1], -X[:, 0]
    s = size / 2.1
    return np.stack([u * s + size / 2, v * s + size / 2], 1), d


def draw(verts, faces, kp, layout, view, size=420, colors=None, title=""):
    img = np.full((size, size, 3), 255, np.uint8)
    uv, depth = project(verts, view, size)
    tri = verts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    cam = np.array([0, 0, 1.0]) if view == "front" else np.array([1.0, 0, 0])
    light = np.abs(n @ (cam + np.array([0, 0.4, 0])) / np.linalg.norm(cam + [0, 0.4, 0]))
    order = np.argsort(-depth[faces].mean(1))
    pts = np.round(uv[faces] * 4).astype(np.int32)
    for f in order:
        base = np.array(colors[f]) if colors is not None else np.array([200, 200, 200])
        c = tuple(int(x) for x in np.clip(base * (0.35 + 0.65 * light[f]), 0, 255))
        cv2.fillConvexPoly(img, pts[f], c, lineType=cv2.LINE_AA, shift=2)
    if kp is not None:
        kuv, _ = project(kp, view, size)
        lay = get_layout(layout)
        for a, b in lay.edge_indices():
            cv2.line(img, tuple(int(x) for x in kuv[a]), tuple(int(x) for x in kuv[b]), (60, 60, 60), 1, cv2.LINE_AA)
        for name, p in zip(lay.joints, kuv):
            col = LEFT if name.startswith("left_") else RIGHT if name.startswith("right_") else MID
            cv2.circle(img, (int(p[0]), int(p[1])), 4, col, -1, cv2.LINE_AA)
    cv2.putText(img, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def main() -> int:
    out_path = sys.argv[1] if len(sys.argv) > 1 else "/work/notes/anny_poses.png"
    model = load_body_model("anny")
    faces = model.faces.numpy()
    layout = "coco17_feet"
    panels = []
    P = poses(model)
    with torch.no_grad():
        for name, view in (("rest", "front"), ("arms raised", "front"), ("step", "front"),
                           ("step", "left"), ("sitting", "left"), ("rest", "parts")):
            p = model.zero_params(1)
            p["pose"] = P[name]
            out = model(**p, layout=layout, vertices=True)
            v, k = out.vertices[0].numpy(), out.keypoints[0].numpy()
            colors = None
            if view == "parts":
                rng = np.random.default_rng(3)
                pal = rng.integers(60, 255, (len(model.part_names), 3))
                colors = pal[model.vertex_part.numpy()[faces[:, 0]]]
                k = None
            panels.append(draw(v, faces, k, layout, "front" if view == "parts" else view, colors=colors,
                               title=f"{name} ({'front' if view == 'parts' else view})"
                               + (" parts" if view == "parts" else "")))
    img = np.concatenate([np.concatenate(panels[:3], 1), np.concatenate(panels[3:], 1)], 0)
    cv2.putText(img, "keypoints: body's LEFT blue, RIGHT red (front views: the body's left is on the image right)",
                (8, img.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    import os
    import tempfile

    d = os.path.dirname(os.path.abspath(out_path))
    fd, tmp = tempfile.mkstemp(dir=d, suffix=".png")
    with os.fdopen(fd, "wb") as f:
        f.write(buf.tobytes())
    os.replace(tmp, out_path)
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
