"""Software renderer vs pyrender (same mesh, same camera), the software rasteriser alone, the
GL platform choice and the fallback notice.

CI runs this with the GL packages installed and PYOPENGL_PLATFORM=osmesa; the pyrender
comparisons skip (saying why) only where no OpenGL platform works at all.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from smplify.camera import Camera
from smplify.render import gl_backend, renderer as renderer_mod
from smplify.render.renderer import get_renderer
from smplify.render.scene import RenderScene, SceneMesh
from smplify.render.software_renderer import SoftwareRenderer


def two_blobs(cam: Camera) -> RenderScene:
    """An icosphere partly in front of a capsule: occlusion between two meshes."""
    s = trimesh.creation.icosphere(subdivisions=4, radius=0.45)
    c = trimesh.creation.capsule(height=1.0, radius=0.3, count=[24, 24])
    c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return RenderScene((SceneMesh(s.vertices + [0.25, 0.05, 2.9], s.faces, (0.35, 0.66, 0.9)),
                        SceneMesh(c.vertices + [-0.2, 0.0, 3.3], c.faces, (1.0, 0.5, 0.42))), cam)


def anny_scene(cam: Camera) -> RenderScene | None:
    try:
        import torch

        from smplify.body.registry import load_body_model

        body = load_body_model("anny")
    except Exception:  # noqa: BLE001 - no anny cache here: the primitives still test the renderers
        return None
    p = body.zero_params(1)
    p["global_orient"] = torch.tensor([[np.pi, 0.0, 0.0]])
    p["transl"] = torch.tensor([[0.1, 0.0, 3.0]])
    with torch.no_grad():
        v = body(**p, vertices=True).vertices[0].numpy()
    return RenderScene((SceneMesh(v, body.faces.numpy(), (0.35, 0.66, 0.9)),), cam)


def gl_renderer():
    if gl_backend.choose_gl_platform() is None:
        pytest.skip("no OpenGL platform works here: " + gl_backend.last_failure())
    return get_renderer("pyrender")


def compare(scene: RenderScene) -> dict:
    a = SoftwareRenderer().render(scene, labels=True)
    b = gl_renderer().render(scene, labels=True)
    iou = (a.mask & b.mask).sum() / max((a.mask | b.mask).sum(), 1)
    both = a.mask & b.mask & (a.labels >= 0) & (b.labels >= 0)
    order = (a.labels[both] == b.labels[both]).mean()
    dz = np.abs(a.depth[both] - b.depth[both])
    return {"iou": iou, "order": order, "dz_median": float(np.median(dz)), "sw": a, "gl": b}


def test_software_vs_pyrender_two_meshes():
    r = compare(two_blobs(Camera.from_fov(320, 240)))
    assert r["iou"] >= 0.98, r["iou"]
    assert r["order"] >= 0.995, r["order"]
    assert r["dz_median"] < 0.005
    assert set(np.unique(r["sw"].labels)) == {-1, 0, 1}  # both meshes visible, one occluding


def test_software_vs_pyrender_anny():
    cam = Camera.from_fov(270, 480)
    scene = anny_scene(cam)
    if scene is None:
        pytest.skip("anny body model not available")
    r = compare(scene)
    assert r["iou"] >= 0.98, r["iou"]
    assert r["dz_median"] < 0.005
    # Shading agrees too (same light model), up to the specular term and 8-bit quantisation.
    m = r["sw"].mask & r["gl"].mask
    assert np.median(np.abs(r["sw"].color[m] - r["gl"].color[m])) < 0.06


def quad(u0, v0, u1, v1, z, cam):
    pts = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
    V = [[(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z] for u, v in pts]
    return np.array(V), np.array([[0, 1, 2], [0, 2, 3]])


def test_software_coverage_depth_and_occlusion():
    cam = Camera(100.0, 100.0, 160.0, 120.0, 320, 240)
    v1, f = quad(100.3, 50.3, 200.3, 150.3, 2.0, cam)
    v2, _ = quad(150.3, 100.3, 250.3, 200.3, 3.0, cam)
    for order in ((0, 1), (1, 0)):  # the nearer quad wins whatever the drawing order
        ms = [SceneMesh(v1, f), SceneMesh(v2, f[:, ::-1])]  # the far one wound the other way
        out = SoftwareRenderer().render(RenderScene(tuple(ms[i] for i in order), cam), labels=True)
        near = order.index(0)
        assert out.labels[100, 150] == near and out.labels[199, 249] == 1 - near
        assert out.mask[50:150, 100:200].all() and out.mask.sum() == 10000 + 10000 - 50 * 50
        assert np.allclose(out.depth[60, 110], 2.0) and np.allclose(out.depth[180, 240], 3.0)
        assert not out.mask[49, 150] and not out.mask[150, 99]


def test_software_perspective_correct_depth():
    cam = Camera(200.0, 200.0, 100.0, 100.0, 200, 200)
    # A plane tilted about y: z = 3 + 0.8 x.
    V = np.array([[-1, -1, 2.2], [1, -1, 3.8], [1, 1, 3.8], [-1, 1, 2.2]], float)
    out = SoftwareRenderer().render(RenderScene((SceneMesh(V, [[0, 1, 2], [0, 2, 3]]),), cam))
    ys, xs = np.nonzero(out.mask)
    dx = (xs + 0.5 - cam.cx) / cam.fx
    # Ray t * (dx, dy, 1) meets z = 3 + 0.8 x at t = 3 / (1 - 0.8 dx).
    assert np.abs(out.depth[ys, xs] - 3.0 / (1.0 - 0.8 * dx)).max() < 1e-4


def test_software_drops_geometry_behind_camera():
    cam = Camera.from_fov(64, 48)
    V = np.array([[-1, -1, -1.0], [1, -1, 2.0], [0, 1, 2.0]])
    out = SoftwareRenderer().render(RenderScene((SceneMesh(V, [[0, 1, 2]]),), cam))
    assert not out.mask.any()
    assert SoftwareRenderer().render(RenderScene((), cam)).color.shape == (48, 64, 3)


def test_forced_software_and_notice(monkeypatch, capsys):
    monkeypatch.setattr(renderer_mod, "_CACHE", {})
    monkeypatch.setattr(renderer_mod, "_NOTICE_SHOWN", False)
    monkeypatch.setenv("SMPLIFY_RENDERER", "software")
    assert get_renderer("auto").name == "software"
    assert capsys.readouterr().err == ""  # asked for: no notice
    monkeypatch.delenv("SMPLIFY_RENDERER")
    monkeypatch.setattr(renderer_mod, "_CACHE", {})
    monkeypatch.setattr(gl_backend, "choose_gl_platform", lambda: None)
    assert get_renderer("auto").name == "software"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "software renderer" in err
    from smplify.errors import RenderError

    with pytest.raises(RenderError, match="--renderer software"):
        get_renderer("pyrender")


def test_gl_failure_mid_run_falls_back(capsys, monkeypatch):
    monkeypatch.setattr(renderer_mod, "_NOTICE_SHOWN", False)

    class Broken(renderer_mod.Renderer):
        name = "pyrender"

        def render(self, scene, *, labels=False):
            raise RuntimeError("GL_OUT_OF_MEMORY")

    r = renderer_mod._FallbackRenderer(Broken())
    out = r.render(two_blobs(Camera.from_fov(64, 48)))
    assert out.mask.any() and r.name == "software"
    assert "GL_OUT_OF_MEMORY" in capsys.readouterr().err


@pytest.mark.slow
def test_platform_chosen_before_opengl_import():
    """In a fresh process: the probe sets PYOPENGL_PLATFORM and never imports OpenGL itself."""
    code = ("import os, sys\nfrom smplify.render.gl_backend import choose_gl_platform\n"
            "p = choose_gl_platform()\n"
            "print(p, 'OpenGL' in sys.modules, os.environ.get('PYOPENGL_PLATFORM'),\n"
            "      os.environ['SMPLIFY_GL_PLATFORM'])\n")
    env = {k: v for k, v in os.environ.items() if k not in ("SMPLIFY_GL_PLATFORM",)}
    env["PYOPENGL_PLATFORM"] = "no-such-platform"  # a bad user setting falls through to the others
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    choice, imported, env_value, recorded = out.stdout.split()
    assert imported == "False"
    assert recorded == ("none" if choice == "None" else choice)
    if choice in ("egl", "osmesa"):
        assert env_value == choice


GOLDEN = os.path.join(os.path.dirname(__file__), "data", "golden_software_two_blobs.png")


def test_software_golden_image():
    """Regression picture of the software renderer (SMPLIFY_UPDATE_GOLDEN=1 rewrites it)."""
    import cv2

    out = SoftwareRenderer().render(two_blobs(Camera.from_fov(160, 120)))
    img = (np.clip(out.color[..., ::-1], 0, 1) * 255 + 0.5).astype(np.uint8)
    if os.environ.get("SMPLIFY_UPDATE_GOLDEN") == "1":
        cv2.imwrite(GOLDEN, img)
    ref = cv2.imread(GOLDEN)
    assert ref is not None, f"missing {GOLDEN}; run with SMPLIFY_UPDATE_GOLDEN=1 to create it"
    diff = np.abs(img.astype(int) - ref.astype(int))
    if os.environ.get("SMPLIFY_DUMP_IMAGES"):
        cv2.imwrite(os.path.join(os.environ["SMPLIFY_DUMP_IMAGES"], "golden_now.png"), img)
    assert diff.mean() < 1.0 and (diff.max(axis=2) > 24).mean() < 0.005
