"""`ViewOptions`: how the pictures look (colours, opacity, resolution, renderer).

The picture functions of :mod:`smplify.render.views` take these. They also take any object with
the same attributes, such as :class:`smplify.io.options.OutputOptions` (which adds the choice of
files to write): :meth:`ViewOptions.of` reads them by name, so this layer never imports the
output layer above it.

>>> ViewOptions(scale=2.0).picture_scale(4000, 3000), ViewOptions().picture_scale(640, 480)
(0.512, 1.0)
"""

from __future__ import annotations

import dataclasses
import math

from smplify.errors import ConfigError
from smplify.render.colors import RGB
from smplify.render.renderer import RENDERER_KINDS

__all__ = ["ViewOptions"]


@dataclasses.dataclass(frozen=True)
class ViewOptions:
    """How to draw.

    Attributes:
        colors: per-person mesh colours (RGB in [0, 1]), cycled; ``None`` = the default palette.
        alpha: mesh opacity over the photo in the overlay, in ``(0, 1]``.
        scale: resolution of the pictures relative to the input image, in ``(0, 4]``.
        max_side: cap on the pictures' longer side in pixels after ``scale``; 0 = no cap.
        renderer: one of :data:`RENDERER_KINDS`.
    """

    colors: tuple[RGB, ...] | None = None
    alpha: float = 0.7
    scale: float = 1.0
    max_side: int = 2048
    renderer: str = "auto"

    def __post_init__(self) -> None:
        if not (isinstance(self.alpha, (int, float)) and 0.0 < self.alpha <= 1.0):
            raise ConfigError(f"alpha must be in (0, 1], got {self.alpha}")
        if not (isinstance(self.scale, (int, float)) and math.isfinite(self.scale) and 0.0 < self.scale <= 4.0):
            raise ConfigError(f"scale must be in (0, 4], got {self.scale}")
        if not (isinstance(self.max_side, int) and self.max_side >= 0):
            raise ConfigError(f"max_side must be a whole number of pixels >= 0, got {self.max_side}")
        if self.renderer not in RENDERER_KINDS:
            raise ConfigError(f"unknown renderer {self.renderer!r}: choose from {', '.join(RENDERER_KINDS)}")
        if self.colors is not None:
            object.__setattr__(self, "colors", tuple(tuple(float(c) for c in col) for col in self.colors))

    @classmethod
    def of(cls, options) -> "ViewOptions":
        """``options`` itself if it is a :class:`ViewOptions`, the defaults for ``None``, else
        one built from its attributes of the same names (missing ones keep their defaults)."""
        if options is None:
            return cls()
        if isinstance(options, cls):
            return options
        names = [f.name for f in dataclasses.fields(cls)]
        return cls(**{n: getattr(options, n) for n in names if hasattr(options, n)})

    def picture_scale(self, width: int, height: int) -> float:
        """Scale from the image to the pictures: ``scale``, reduced so the longer side fits ``max_side``."""
        s = float(self.scale)
        if self.max_side and max(width, height) * s > self.max_side:
            s = self.max_side / max(width, height)
        return s
