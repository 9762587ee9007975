"""`OutputOptions`: which files smplify writes and how the pictures look, and their CLI flags.

>>> import argparse
>>> p = argparse.ArgumentParser(); add_output_arguments(p)
>>> o = OutputOptions.from_args(p.parse_args(["--views", "overlay,side", "--alpha", "0.5"]))
>>> o.views, o.alpha, o.mesh_formats
(('overlay', 'side'), 0.5, ('obj', 'glb'))
"""

from __future__ import annotations

import argparse
import dataclasses
import math

from smplify.appearance.options import AppearanceOptions
from smplify.errors import ConfigError

__all__ = ["OutputOptions", "add_output_arguments", "VIEW_NAMES", "MESH_FORMATS", "RENDERERS",
           "VIDEO_CODECS"]

#: Pictures smplify can draw; ``report`` puts the other three on one sheet.
VIEW_NAMES = ("overlay", "side", "keypoints", "report")
MESH_FORMATS = ("obj", "ply", "glb")
RENDERERS = ("auto", "pyrender", "software")
#: ``auto`` tries H.264 ('avc1'), then MPEG-4 Part 2 ('mp4v', fast, not playable in browsers);
#: VP9 ('vp09') plays in browsers but encodes 0.26 CPU-s per 540x960 frame (see smplify.io.video_writer).
VIDEO_CODECS = ("auto", "avc1", "vp09", "mp4v")

RGB = tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class OutputOptions:
    """What to write and how to draw it.

    Attributes:
        views: pictures to render, a subset of :data:`VIEW_NAMES` (empty: render nothing).
        mesh_formats: mesh files to write per person, a subset of :data:`MESH_FORMATS`.
        write_npz: also write ``result.npz`` (arrays: parameters, vertices, faces, keypoints).
        colors: per-person mesh colours (RGB in [0, 1]), cycled; ``None`` = the default palette.
        alpha: mesh opacity over the photo in the overlay, in ``(0, 1]``.
        scale: resolution of the pictures relative to the input image, in ``(0, 4]``.
        max_side: cap on the pictures' longer side in pixels after ``scale`` (phone photos are
            drawn at most this big); 0 = no cap.
        world: write meshes y-up (camera coordinates rotated 180 degrees about x: x right, y up,
            z towards the viewer), which Blender's glTF/OBJ importers expect; default is OpenCV
            camera coordinates (x right, y down, z forward, metres).
        renderer: ``software`` (the default: numpy, no start-up; the same pictures as OpenGL and
            as fast up to 1920 px wide, where pyrender's first picture in a process costs about a
            second of GL probing and set-up), ``pyrender`` (OpenGL through EGL or OSMesa) or
            ``auto`` (pyrender when EGL or OSMesa works, else software).
        video_codec: one of :data:`VIDEO_CODECS` for overlay videos.
        appearance: colours from the image (texture maps, vertex colours; off by default), see
            :class:`smplify.appearance.options.AppearanceOptions` and :mod:`smplify.io.appearance_outputs`.
    """

    views: tuple[str, ...] = VIEW_NAMES
    mesh_formats: tuple[str, ...] = ("obj", "glb")
    write_npz: bool = True
    colors: tuple[RGB, ...] | None = None
    alpha: float = 0.7
    scale: float = 1.0
    max_side: int = 2048
    world: bool = False
    renderer: str = "software"
    video_codec: str = "auto"
    appearance: AppearanceOptions = AppearanceOptions()

    def __post_init__(self) -> None:
        object.__setattr__(self, "views", tuple(self.views))
        object.__setattr__(self, "mesh_formats", tuple(f.lower().lstrip(".") for f in self.mesh_formats))
        for v in self.views:
            if v not in VIEW_NAMES:
                raise ConfigError(f"unknown view {v!r}: choose from {', '.join(VIEW_NAMES)} (or 'none')")
        for f in self.mesh_formats:
            if f not in MESH_FORMATS:
                raise ConfigError(f"unknown mesh format {f!r}: choose from {', '.join(MESH_FORMATS)} (or 'none')")
        if not (isinstance(self.alpha, (int, float)) and 0.0 < self.alpha <= 1.0):
            raise ConfigError(f"--alpha must be in (0, 1], got {self.alpha}")
        if not (isinstance(self.scale, (int, float)) and math.isfinite(self.scale) and 0.0 < self.scale <= 4.0):
            raise ConfigError(f"--render-scale must be in (0, 4], got {self.scale}")
        if not (isinstance(self.max_side, int) and self.max_side >= 0):
            raise ConfigError(f"--max-side must be a whole number of pixels >= 0, got {self.max_side}")
        if self.renderer not in RENDERERS:
            raise ConfigError(f"unknown renderer {self.renderer!r}: choose from {', '.join(RENDERERS)}")
        if self.video_codec not in VIDEO_CODECS:
            raise ConfigError(f"unknown video codec {self.video_codec!r}: choose from {', '.join(VIDEO_CODECS)}")
        if self.colors is not None:
            cols = tuple(tuple(float(c) for c in col) for col in self.colors)
            if not cols or any(len(c) != 3 or not all(0.0 <= x <= 1.0 for x in c) for c in cols):
                raise ConfigError(f"colors must be RGB triples in [0, 1], got {self.colors}")
            object.__setattr__(self, "colors", cols)

    @property
    def renders_anything(self) -> bool:
        return bool(self.views)

    def picture_scale(self, width: int, height: int) -> float:
        """Scale from the image to the pictures: ``scale``, reduced so the longer side fits ``max_side``.

        >>> OutputOptions().picture_scale(4000, 3000), OutputOptions().picture_scale(640, 480)
        (0.512, 1.0)
        """
        s = float(self.scale)
        if self.max_side and max(width, height) * s > self.max_side:
            s = self.max_side / max(width, height)
        return s

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "OutputOptions":
        """Options from flags added by :func:`add_output_arguments` (missing flags: defaults)."""
        d = cls()
        views = _list_flag(getattr(args, "views", None), d.views, VIEW_NAMES)
        if getattr(args, "no_render", False):
            views = ()
        fmts = _list_flag(getattr(args, "mesh_format", None), d.mesh_formats, MESH_FORMATS)
        colors = getattr(args, "colors", None)
        return cls(
            views=views, mesh_formats=fmts,
            write_npz=not getattr(args, "no_npz", False),
            colors=None if not colors else _parse_colors(colors),
            alpha=_num(getattr(args, "alpha", None), d.alpha),
            scale=_num(getattr(args, "render_scale", None), d.scale),
            max_side=int(_num(getattr(args, "max_side", None), d.max_side)),
            world=bool(getattr(args, "world", False)),
            renderer=getattr(args, "renderer", None) or d.renderer,
            video_codec=getattr(args, "video_codec", None) or d.video_codec,
            appearance=AppearanceOptions(texture=bool(getattr(args, "texture", False)),
                                         vertex_colors=bool(getattr(args, "vertex_colors", False)),
                                         texture_size=int(_num(getattr(args, "texture_size", None),
                                                               d.appearance.texture_size))),
        )


def _parse_colors(colors) -> tuple:
    # smplify.render loads torch (its package imports the renderers): only when colours are given
    from smplify.render.colors import parse_color

    return tuple(parse_color(c) for c in colors)


def _num(value, default: float) -> float:
    return default if value is None else float(value)


def _list_flag(value, default: tuple[str, ...], allowed: tuple[str, ...]) -> tuple[str, ...]:
    if value is None:
        return default
    items = [v.strip().lower() for v in str(value).split(",") if v.strip()]
    if items in (["none"], []):
        return ()
    if items == ["all"]:
        return allowed
    return tuple(dict.fromkeys(items))


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the output flags (an "outputs" argument group) to ``parser``."""
    g = parser.add_argument_group("outputs")
    g.add_argument("--views", metavar="LIST",
                   help="pictures to draw, comma-separated from " + ",".join(VIEW_NAMES)
                   + " ('all' or 'none'; default: all)")
    g.add_argument("--no-render", action="store_true", help="draw no pictures (same as --views none)")
    g.add_argument("--mesh-format", metavar="LIST",
                   help="mesh files per person, comma-separated from obj,ply,glb or 'none' (default: obj,glb)")
    g.add_argument("--no-npz", action="store_true", help="do not write result.npz")
    g.add_argument("--world", action="store_true",
                   help="write meshes y-up (x right, y up, z towards the viewer) for Blender; "
                        "default: OpenCV camera coordinates (x right, y down, z forward, metres)")
    g.add_argument("--colors", nargs="+", metavar="COLOR",
                   help="per-person mesh colours: #rrggbb, r,g,b (0-255) or names (blue coral green ...)")
    g.add_argument("--alpha", type=float, metavar="A", help="mesh opacity over the photo, (0, 1] (default: 0.7)")
    g.add_argument("--render-scale", type=float, metavar="S",
                   help="picture resolution relative to the input image (default: 1.0)")
    g.add_argument("--max-side", type=int, metavar="PX",
                   help="largest picture side in pixels after --render-scale, 0 = no limit (default: 2048)")
    g.add_argument("--renderer", choices=RENDERERS,
                   help="software (default: no start-up, the same pictures), pyrender (OpenGL via EGL/OSMesa) "
                        "or auto (pyrender when OpenGL works, else software)")
    g.add_argument("--texture", action="store_true",
                   help="colour each body from the photo: person_<i>_textured.glb / .obj+.mtl+.png and "
                        "overlay_textured.png, side_textured.png")
    g.add_argument("--vertex-colors", action="store_true",
                   help="per-vertex colours from the photo: person_<i>_colors.ply")
    g.add_argument("--texture-size", type=int, metavar="PX", help="texture side in texels (default: 1024)")
    g.add_argument("--video-codec", choices=VIDEO_CODECS,
                   help="overlay video codec: auto (avc1, else mp4v; default), or one of them (vp09 plays in "
                        "browsers but encodes 0.26 CPU-s per frame)")
