"""Rendering: OpenGL (pyrender on EGL/OSMesa) with a numpy software fallback, and the pictures.

Meshes and cameras are in OpenCV camera coordinates; the OpenGL conversion happens only inside
:mod:`smplify.render.pyrender_renderer`. Per-frame use::

    from smplify.render import get_renderer, render_overlay, SceneMesh
    r = get_renderer()                      # once
    frame = render_overlay(image_bgr, [SceneMesh(verts, faces, color)], camera, options, renderer=r)
"""

from smplify.render.renderer import Renderer, RenderOutput, available_renderer, get_renderer
from smplify.render.scene import RenderScene, SceneMesh, side_view_scene
from smplify.render.view_options import ViewOptions
from smplify.render.views import (draw_keypoints, make_report, person_meshes, render_overlay,
                                  render_result_overlay, render_side,
                                  report_caption)

__all__ = ["Renderer", "RenderOutput", "get_renderer", "available_renderer", "RenderScene", "SceneMesh",
           "side_view_scene", "ViewOptions", "render_overlay", "render_result_overlay", "render_side", "draw_keypoints", "make_report",
           "person_meshes", "report_caption"]
