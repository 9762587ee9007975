""":func:`get_renderer`, which picks a renderer that works here (the interface is in
:mod:`smplify.render.interface`, re-exported here).

``get_renderer("auto")`` returns the OpenGL renderer (pyrender on EGL or OSMesa, decided by
:mod:`smplify.render.gl_backend` before OpenGL is imported) when one works, else the software
renderer, which prints a one-line notice when it takes over. Renderers are cached per process
and kind: build once, call :meth:`Renderer.render` per frame.
"""

from __future__ import annotations

import os
import sys
import threading

from smplify.errors import ConfigError, RenderError
from smplify.render import gl_backend
from smplify.render.interface import Renderer, RenderOutput
from smplify.render.pyrender_renderer import PyrenderRenderer
from smplify.render.scene import RenderScene
from smplify.render.software_renderer import SoftwareRenderer

__all__ = ["RenderOutput", "Renderer", "get_renderer", "available_renderer", "RENDERER_KINDS"]

#: What :func:`get_renderer` accepts.
RENDERER_KINDS = ("auto", "pyrender", "software")


class _FallbackRenderer(Renderer):
    """The OpenGL renderer, replaced for good by the software one if a render ever fails."""

    def __init__(self, gl: Renderer) -> None:
        self._active = gl

    @property
    def name(self) -> str:  # type: ignore[override]
        return self._active.name

    def render(self, scene: RenderScene, *, labels: bool = False) -> RenderOutput:
        if self._active.name == "software":
            return self._active.render(scene, labels=labels)
        try:
            return self._active.render(scene, labels=labels)
        except Exception as e:  # noqa: BLE001 - whatever GL raised, the picture still gets drawn
            self._active = _software(f"OpenGL rendering failed ({e})")
            return self._active.render(scene, labels=labels)


_CACHE: dict[str, Renderer] = {}
_LOCK = threading.Lock()
_NOTICE_SHOWN = False


def _software(reason: str | None) -> Renderer:
    global _NOTICE_SHOWN
    if reason and not _NOTICE_SHOWN:
        print(f"smplify: {reason}; using the built-in software renderer (slower, same pictures)",
              file=sys.stderr)
        _NOTICE_SHOWN = True
    return SoftwareRenderer()


def get_renderer(kind: str = "auto") -> Renderer:
    """A renderer of ``kind`` (``auto``, ``pyrender`` or ``software``), cached per process.

    ``SMPLIFY_RENDERER=software`` (or ``pyrender``) in the environment overrides ``auto``.

    Raises:
        ConfigError: for an unknown kind.
        RenderError: for ``pyrender`` when no OpenGL platform works here.
    """
    if kind == "auto":
        kind = os.environ.get("SMPLIFY_RENDERER", "auto") or "auto"
    if kind not in RENDERER_KINDS:
        raise ConfigError(f"unknown renderer {kind!r}: choose auto, pyrender or software")
    with _LOCK:
        if kind in _CACHE:
            return _CACHE[kind]
        if kind == "software":
            r = _software(None)
        else:
            platform = gl_backend.choose_gl_platform()
            if platform is None:
                if kind == "pyrender":
                    raise RenderError("no OpenGL platform works here (" + gl_backend.last_failure()
                                      + "); install libegl1 or libosmesa6, or use --renderer software")
                r = _software("no working OpenGL (EGL/OSMesa) found: " + gl_backend.last_failure())
            else:
                try:
                    r = PyrenderRenderer()
                except Exception as e:  # noqa: BLE001 - any GL failure means: fall back
                    if kind == "pyrender":
                        raise RenderError(f"pyrender could not start on {platform}: {e}") from e
                    r = _software(f"OpenGL ({platform}) failed to start: {e}")
                else:
                    if kind == "auto":
                        r = _FallbackRenderer(r)
        _CACHE[kind] = r
        return r


def available_renderer() -> str:
    """Name of the renderer ``get_renderer("auto")`` gives here: ``"pyrender"`` or ``"software"``."""
    return get_renderer("auto").name
