"""The renderer interface and what a render returns.

Both backends (:mod:`smplify.render.pyrender_renderer`, :mod:`smplify.render.software_renderer`)
implement :class:`Renderer`; :mod:`smplify.render.renderer` picks one. Kept apart from the picking
so the backends import the interface without importing the module that imports them.
"""

from __future__ import annotations

import abc
import dataclasses

import numpy as np

from smplify.render.scene import RenderScene

__all__ = ["RenderOutput", "Renderer"]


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
