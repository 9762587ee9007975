"""The renderer interface, its output, and :func:`get_renderer`, which picks one that works here.

``get_renderer("auto")`` returns the OpenGL renderer (pyrender on EGL or OSMesa, decided by
:mod:`smplify.render.gl_backend` before OpenGL is imported) when one works, else the software
renderer, which prints a one-line notice when it takes over. Renderers are cached per process
and kind: build once, call :meth:`Renderer.render` per frame.
"""

from __future__ import annotations

import abc
import dataclasses
import os
import sys
import threading

import numpy as np

from smplify.errors import ConfigError, RenderError
from smplify.render.scene import RenderScene

__all__ = ["RenderOutput", "Renderer", "get_renderer", "available_renderer"]


@dataclasses.dataclass(frozen=True, eq=False)
class RenderOutput:
    """One rendered picture.

    Attributes:
        color: ``(H, W, 3)`` float32 RGB in [0, 1], premultiplied by ``coverage`` (black where
            nothing was drawn).
        depth: ``(H, W)`` float32 camera-space z of the nearest surface, metres, 0 = background.
        mask: ``(H, W)`` bool, pixels whose centre a mesh covers.
        coverage: ``(H, W)`` float32 in [0, 1], the antialiased coverage (the OpenGL renderer
            multisamples edges; the software renderer's is ``mask``). Composite as
            ``image * (1 - a * coverage) + a * color`` for opacity ``a``.
        labels: ``(H, W)`` int16, index of the nearest mesh (-1 = background), or ``None`` unless
            asked for.
    """

    color: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    coverage: np.ndarray
    labels: np.ndarray | None = None


class Renderer(abc.ABC):
    """Draws a :class:`RenderScene` with one depth buffer for all of its meshes."""

    #: ``"pyrender"`` or ``"software"``.
    name: str

    @abc.abstractmethod
    def render(self, scene: RenderScene, *, labels: bool = False) -> RenderOutput:
        """Render ``scene`` at ``scene.camera``'s size; ``labels=True`` also fills ``labels``."""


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
    from smplify.render.software_renderer import SoftwareRenderer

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
    if kind not in ("auto", "pyrender", "software"):
        raise ConfigError(f"unknown renderer {kind!r}: choose auto, pyrender or software")
    with _LOCK:
        if kind in _CACHE:
            return _CACHE[kind]
        if kind == "software":
            r = _software(None)
        else:
            from smplify.render import gl_backend

            platform = gl_backend.choose_gl_platform()
            if platform is None:
                if kind == "pyrender":
                    raise RenderError("no OpenGL platform works here (" + gl_backend.last_failure()
                                      + "); install libegl1 or libosmesa6, or use --renderer software")
                r = _software("no working OpenGL (EGL/OSMesa) found: " + gl_backend.last_failure())
            else:
                try:
                    from smplify.render.pyrender_renderer import PyrenderRenderer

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
