"""The public surface: what each package's ``__all__`` promises exists, and changes only on purpose.

In the spirit of kornia's ``test_api_surface``: a package's exported names are listed here, so
adding or removing one is a deliberate edit of this file too. ``smplify``'s own list is still
growing (the fitting API), so for it only "every exported name resolves" is checked.
"""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

PUBLIC = {
    "smplify.keypoints": ["Keypoints2D", "Keypoints3D", "PersonMask", "Layout", "get_layout", "layout_names",
                          "register_layout",
                          "convert_layout", "layout_mapping"],
    "smplify.body": ["BodyModel", "BodyOutput", "AnnyBody", "load_body_model"],
    "smplify.detectors": ["Detector", "read_image", "create_detector", "available_detectors"],
    "smplify.priors": ["load_pose_prior", "GMMPosePrior", "VAEPosePrior", "load_corpus",
                       "load_raw_corpus", "BendingPrior", "ShapePrior", "CapsulePenalty", "GravityPrior"],
    "smplify.io": ["OutputOptions", "add_output_arguments", "load_result", "result_vertices",
                   "write_result_json", "write_result_npz", "write_fit_outputs", "write_mesh",
                   "VideoWriter", "atomic_path", "atomic_write_bytes", "atomic_write_text",
                   "atomic_save_npz", "atomic_torch_save", "ensure_output_dir"],
    "smplify.appearance": ["AppearanceOptions", "extract_appearance", "video_appearance", "combine_appearances",
                           "PersonAppearance", "VertexColors", "TextureMap", "UVLayout", "SeamSplit",
                           "body_uv_layout"],
    "smplify.render": ["Renderer", "RenderOutput", "get_renderer", "available_renderer", "RenderScene",
                       "SceneMesh", "side_view_scene", "ViewOptions", "render_overlay", "render_result_overlay",
                       "render_side", "draw_keypoints", "make_report", "person_meshes",
                       "report_caption"],
    "smplify.register": ["RegisterConfig", "ScanStage", "register_scan", "register_sequence"],
}

# Every module of these packages declares __all__ and every name in it exists.
MODULE_PACKAGES = ("smplify.keypoints", "smplify.body", "smplify.detectors", "smplify.priors",
                   "smplify.io", "smplify.render", "smplify.appearance")


def _check_resolves(modname: str) -> list[str]:
    mod = importlib.import_module(modname)
    names = list(mod.__all__)
    assert len(names) == len(set(names)), f"{modname}.__all__ lists a name twice: {names}"
    return [n for n in names if not hasattr(mod, n)]


@pytest.mark.parametrize("modname", sorted(PUBLIC))
def test_package_surface(modname):
    mod = importlib.import_module(modname)
    assert sorted(mod.__all__) == sorted(PUBLIC[modname]), (
        f"{modname}.__all__ changed; if on purpose, update PUBLIC in {__file__}")
    assert _check_resolves(modname) == []


def test_smplify_all_resolves():
    assert _check_resolves("smplify") == []
    assert {"SmplifyError", "__version__"} <= set(importlib.import_module("smplify").__all__)


def test_every_module_all_resolves():
    """In a fresh process (importing every module must not disturb this one, e.g. bind OpenGL)."""
    code = r"""
import importlib, pkgutil, sys
bad = []
for pkg in sys.argv[1:]:
    for info in pkgutil.iter_modules(importlib.import_module(pkg).__path__):
        if info.name.startswith("_"):
            continue
        name = f"{pkg}.{info.name}"
        mod = importlib.import_module(name)
        names = getattr(mod, "__all__", None)
        if names is None:
            bad.append(f"{name}: no __all__")
        else:
            bad += [f"{name}.{n}" for n in names if not hasattr(mod, n)]
            if len(names) != len(set(names)):
                bad.append(f"{name}: a name listed twice")
print("OpenGL imported" if "OpenGL" in sys.modules else "", *bad, sep="\n")
"""
    out = subprocess.run([sys.executable, "-c", code, *MODULE_PACKAGES], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "", out.stdout


HEAVY = ("torch", "cv2", "onnxruntime", "trimesh", "pyrender")


def _heavy_modules_after(code: str) -> str:
    """The heavy packages loaded in a fresh interpreter after running ``code``."""
    probe = f"{code}\nimport sys; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


def test_light_imports():
    """``import smplify``, the CLI entry point and the package inits stay free of torch and OpenCV."""
    code = "import smplify, smplify.cli.main, smplify.detectors, smplify.priors, smplify.io"
    assert _heavy_modules_after(code) == "[]"


def test_cli_help_is_light():
    """``smplify --help`` builds every command's parser; none may import torch or OpenCV for it."""
    code = "from smplify.cli.main import build_parser; build_parser().format_help()"
    assert _heavy_modules_after(code) == "[]", "a command module imports a heavy package at module level"
