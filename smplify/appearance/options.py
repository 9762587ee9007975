"""`AppearanceOptions`: whether and how to colour the fitted bodies from the images."""

from __future__ import annotations

import dataclasses

from smplify.errors import ConfigError

__all__ = ["AppearanceOptions"]


@dataclasses.dataclass(frozen=True)
class AppearanceOptions:
    """What appearance to compute after fitting (rendering and exports use it; fits never change).

    Attributes:
        texture: make a UV texture map per person (needs a body model with texture
            coordinates: anny, or an SMPL-family file carrying ``vt`` / ``ft``).
        vertex_colors: colour each vertex from the image.
        texture_size: texture side in texels (a power of two is usual; 16..8192).
        depth_max_side: the visibility depth pass is rendered at most this big (longer side, px).
    """

    texture: bool = False
    vertex_colors: bool = False
    texture_size: int = 1024
    depth_max_side: int = 2048

    def __post_init__(self) -> None:
        if not (isinstance(self.texture_size, int) and 16 <= self.texture_size <= 8192):
            raise ConfigError(f"texture size must be a whole number in 16..8192, got {self.texture_size}")
        if not (isinstance(self.depth_max_side, int) and self.depth_max_side >= 64):
            raise ConfigError(f"depth_max_side must be a whole number >= 64, got {self.depth_max_side}")

    @property
    def wanted(self) -> bool:
        return bool(self.texture or self.vertex_colors)
