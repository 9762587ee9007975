"""Appearance: colours of the fitted bodies from the images, computed after fitting.

Per-vertex colours and UV texture maps for the visible surface (visibility from a depth pass of
everybody), filled over the unseen surface; several frames combine by visibility and viewing
angle. Fits are never changed. ::

    from smplify.appearance import AppearanceOptions, extract_appearance, video_appearance
    apps = extract_appearance(image_bgr, vertices, faces, camera, body=body,
                              options=AppearanceOptions(texture=True, vertex_colors=True))
"""

from __future__ import annotations

from smplify._lazy import lazy_exports

from smplify.appearance.options import AppearanceOptions

__all__ = ["AppearanceOptions", "extract_appearance", "video_appearance", "combine_appearances", "PersonAppearance",
           "VertexColors", "TextureMap", "UVLayout", "SeamSplit", "body_uv_layout"]

# name -> module, imported on first use (the options stay free of torch and OpenCV).
_LAZY = {
    "extract_appearance": "smplify.appearance.extract",
    "PersonAppearance": "smplify.appearance.extract",
    "video_appearance": "smplify.appearance.combine",
    "combine_appearances": "smplify.appearance.combine",
    "VertexColors": "smplify.appearance.vertex_colors",
    "TextureMap": "smplify.appearance.texture_map",
    "UVLayout": "smplify.appearance.uv_layout",
    "SeamSplit": "smplify.appearance.uv_layout",
    "body_uv_layout": "smplify.appearance.body_uv",
}

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
