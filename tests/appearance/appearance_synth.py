"""Synthetic scenes with known appearance: the anny body painted with a known texture, its photo
rendered unlit by the software renderer, so every colour and every visibility is known."""

from __future__ import annotations

import numpy as np
import torch

from smplify.appearance.body_uv import body_uv_layout
from smplify.body.registry import load_body_model
from smplify.camera import Camera
from smplify.render.scene import RenderScene, SceneMesh
from smplify.render.software_renderer import SoftwareRenderer

CAM = Camera.from_fov(320, 400, 50.0)
BACKGROUND = (40, 160, 60)  # BGR, a colour the test texture never has


def anny():
    return load_body_model("anny")


def posed_vertices(body, yaw: float = 0.0, transl=(0.0, 0.1, 2.6)) -> np.ndarray:
    """``(V, 3)`` camera-space vertices: the rest pose upright (OpenCV: y down), facing the camera,
    turned ``yaw`` radians about the vertical."""
    import roma

    p = body.zero_params(1)
    flip = roma.rotvec_to_rotmat(torch.tensor([np.pi, 0.0, 0.0]))   # model +y up -> camera -y
    turn = roma.rotvec_to_rotmat(torch.tensor([0.0, float(yaw), 0.0]))
    p["global_orient"] = roma.rotmat_to_rotvec(turn @ flip)[None].float()
    p["transl"] = torch.tensor([transl], dtype=torch.float32)
    with torch.no_grad():
        return body(**p, vertices=True).vertices[0].numpy()


def truth_texture(size: int = 512) -> np.ndarray:
    """``(size, size, 3)`` uint8 RGB: smooth colour ramps plus a coarse checker (no green)."""
    y, x = np.mgrid[0:size, 0:size] / size
    check = ((np.floor(x * 8) + np.floor(y * 8)) % 2)[..., None]
    rgb = np.stack([0.2 + 0.7 * x, 0.1 + 0.1 * check[..., 0], 0.2 + 0.7 * y], -1)
    return (255 * np.clip(rgb * (0.75 + 0.25 * check), 0, 1)).astype(np.uint8)


def photo(body, vertices, texture_rgb, cam: Camera = CAM):
    """The unlit photo (BGR) of the textured body on a plain background, and the body's mask."""
    s = body_uv_layout(body).split()
    mesh = SceneMesh(np.asarray(vertices)[s.vertex], s.faces, uv=s.uv, texture=texture_rgb)
    out = SoftwareRenderer().render(RenderScene((mesh,), cam, ambient=1.0))
    img = np.empty((cam.height, cam.width, 3), np.uint8)
    img[:] = BACKGROUND
    img[out.mask] = np.clip(out.color[out.mask][:, ::-1] * 255 + 0.5, 0, 255).astype(np.uint8)
    return img, out.mask
