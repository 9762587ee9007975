"""Pinhole camera (OpenCV convention) shared by the fitter, the renderer and the files.

Camera coordinates: x right, y down, z forward (into the scene), metres. Pixel coordinates:
x right, y down, origin at the top-left corner of the top-left pixel (so the centre of pixel
(0, 0) is (0.5, 0.5)); ``cx = W / 2`` centres the principal point. No lens distortion.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from smplify.errors import ConfigError

__all__ = ["Camera", "project_points", "DEFAULT_FOV_DEG", "exif_focal_px", "resolve_camera", "parse_intrinsics"]

#: Horizontal-or-vertical field of view (degrees, of the image's longer side) assumed for a photo
#: with no EXIF focal length and no user setting: 55 degrees is a typical phone/compact main camera
#: (26-28 mm equivalent lens over a 36 mm side gives 65-69 deg on the diagonal, ~55 on the long side).
DEFAULT_FOV_DEG = 55.0


@dataclasses.dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics of one image.

    Attributes:
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels.
        width, height: image size in pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in vals) or self.fx <= 0 or self.fy <= 0:
            raise ConfigError(f"camera focal lengths must be positive and finite, got fx={self.fx}, fy={self.fy}")
        if self.width <= 0 or self.height <= 0:
            raise ConfigError(f"camera image size must be positive, got {self.width}x{self.height}")

    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float = DEFAULT_FOV_DEG) -> "Camera":
        """Square pixels, centred principal point, ``fov_deg`` across the image's longer side."""
        if not 1.0 < fov_deg < 179.0:
            raise ConfigError(f"field of view must be between 1 and 179 degrees, got {fov_deg}")
        f = 0.5 * max(width, height) / math.tan(math.radians(fov_deg) / 2)
        return cls(f, f, width / 2.0, height / 2.0, int(width), int(height))

    @classmethod
    def from_focal(cls, width: int, height: int, focal_px: float) -> "Camera":
        """Square pixels of focal length ``focal_px``, centred principal point."""
        return cls(float(focal_px), float(focal_px), width / 2.0, height / 2.0, int(width), int(height))

    @property
    def fov_deg(self) -> float:
        """Field of view across the longer image side, degrees."""
        f = self.fx if self.width >= self.height else self.fy
        return math.degrees(2 * math.atan(0.5 * max(self.width, self.height) / f))

    def K(self) -> np.ndarray:
        """``(3, 3)`` float64 intrinsic matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)

    def K_tensor(self, dtype=torch.float32, device=None) -> torch.Tensor:
        return torch.as_tensor(self.K(), dtype=dtype, device=device)

    def to_dict(self) -> dict:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height}

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        return cls(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]),
                   int(d["width"]), int(d["height"]))

    def scaled(self, s: float) -> "Camera":
        """The same camera for the image resized by ``s``."""
        return Camera(self.fx * s, self.fy * s, self.cx * s, self.cy * s,
                      max(1, round(self.width * s)), max(1, round(self.height * s)))


def project_points(points: torch.Tensor, K: torch.Tensor, min_depth: float = 1e-3) -> torch.Tensor:
    """Project camera-space points to pixels.

    Args:
        points: ``(..., N, 3)`` metres, OpenCV camera coordinates.
        K: ``(3, 3)`` or ``(..., 3, 3)`` intrinsics (broadcast against ``points``' batch dims).
        min_depth: depths are clamped to at least this (metres), so points behind the camera
            give finite (meaningless) pixels instead of inf/NaN.
    Returns:
        ``(..., N, 2)`` pixel coordinates.

    >>> K = torch.tensor([[100., 0, 50], [0, 100., 40], [0, 0, 1]])
    >>> project_points(torch.tensor([[[0.1, -0.2, 2.0]]]), K)
    tensor([[[55., 30.]]])
    """
    z = points[..., 2:3].clamp(min=min_depth)
    f = K.diagonal(dim1=-2, dim2=-1)[..., None, :2]    # (..., 1, 2): fx, fy
    c = K[..., None, :2, 2]                             # (..., 1, 2): cx, cy
    return points[..., :2] / z * f + c


def exif_focal_px(image, width: int | None = None, height: int | None = None) -> float | None:
    """Focal length in pixels from an image's EXIF, or ``None`` when it has none usable.

    Uses, in order: ``FocalLengthIn35mmFilm`` (``f_px = f35 / 36 * max(W, H)``, the 35 mm frame
    being 36 mm wide); ``FocalLength`` (mm) with ``FocalPlaneXResolution`` and its unit (the
    sensor's pixels per mm, rescaled when the image was resized). Nothing else is guessed.

    Args:
        image: a path or a ``PIL.Image``.
        width, height: the image size in pixels (default: the file's own size).
    """
    try:
        from PIL import Image

        im = image if hasattr(image, "getexif") else Image.open(image)
        exif = im.getexif()
        W = int(width or im.size[0])
        H = int(height or im.size[1])
        sub = exif.get_ifd(0x8769) if hasattr(exif, "get_ifd") else {}
    except Exception:  # noqa: BLE001 - unreadable EXIF is just "no EXIF"
        return None
    tags = dict(exif)
    tags.update(sub or {})
    f35 = tags.get(0xA405)  # FocalLengthIn35mmFilm
    try:
        if f35 is not None and float(f35) > 0:
            return float(f35) / 36.0 * max(W, H)
        f_mm = tags.get(0x920A)  # FocalLength
        xres = tags.get(0xA20E)  # FocalPlaneXResolution
        unit = int(tags.get(0xA210, 2))  # FocalPlaneResolutionUnit: 2 inch, 3 cm, 4 mm, 5 um
        if f_mm is not None and xres is not None and float(f_mm) > 0 and float(xres) > 0:
            per_mm = float(xres) / {2: 25.4, 3: 10.0, 4: 1.0, 5: 1e-3}.get(unit, 25.4)
            px = float(f_mm) * per_mm
            # FocalPlaneXResolution refers to the original sensor image; rescale to this size
            ow = tags.get(0xA002)  # PixelXDimension
            if ow and int(ow) > 0 and int(ow) != W:
                px *= W / float(ow)
            return px if math.isfinite(px) and px > 0 else None
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return None


def parse_intrinsics(text: str, width: int, height: int) -> Camera:
    """``"fx,fy,cx,cy"`` (pixels) -> :class:`Camera`; raises :class:`ConfigError` when malformed."""
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        vals = []
    if len(vals) != 4:
        raise ConfigError(f"--intrinsics {text!r} must be four numbers fx,fy,cx,cy in pixels, "
                          "e.g. 1500,1500,960,540")
    if not all(math.isfinite(v) for v in vals) or vals[0] <= 0 or vals[1] <= 0:
        raise ConfigError(f"--intrinsics {text!r} needs positive focal lengths fx, fy and finite cx, cy "
                          "in pixels, e.g. 1500,1500,960,540")
    return Camera(vals[0], vals[1], vals[2], vals[3], int(width), int(height))


def resolve_camera(width: int, height: int, *, camera: Camera | None = None, focal: float | None = None,
                   fov: float | None = None, intrinsics: str | None = None,
                   image=None) -> tuple[Camera, str]:
    """The intrinsics of an image, by trust: the user's ``camera`` / ``intrinsics`` / ``focal`` /
    ``fov``; else the image's EXIF focal length; else :data:`DEFAULT_FOV_DEG`.

    Args:
        width, height: image size, pixels.
        camera, focal, fov, intrinsics: user settings (at most one of them).
        image: path or ``PIL.Image`` to read EXIF from (optional).
    Returns:
        ``(camera, source)`` with ``source`` one of ``"user"``, ``"exif"``, ``"default"``.
    Raises:
        ConfigError: more than one user setting, or an invalid value.
    """
    given = [n for n, v in (("camera", camera), ("focal", focal), ("fov", fov), ("intrinsics", intrinsics))
             if v is not None]
    if len(given) > 1:
        raise ConfigError(f"give only one of --focal, --fov, --intrinsics (got {', '.join(given)})")
    if camera is not None:
        if (camera.width, camera.height) != (int(width), int(height)):
            raise ConfigError(f"camera is for a {camera.width}x{camera.height} image but the image is "
                              f"{width}x{height}; use Camera.scaled() or pass the right size")
        return camera, "user"
    if intrinsics is not None:
        return parse_intrinsics(intrinsics, width, height), "user"
    if focal is not None:
        if not (math.isfinite(float(focal)) and float(focal) > 0):
            raise ConfigError(f"--focal {focal} must be a positive focal length in pixels")
        return Camera.from_focal(width, height, float(focal)), "user"
    if fov is not None:
        if not (math.isfinite(float(fov)) and 1.0 < float(fov) < 179.0):
            raise ConfigError(f"--fov {fov} must be a field of view between 1 and 179 degrees "
                              "(across the longer image side), e.g. --fov 55")
        return Camera.from_fov(width, height, float(fov)), "user"
    if image is not None:
        f = exif_focal_px(image, width, height)
        if f is not None and 0.1 * max(width, height) < f < 50 * max(width, height):
            return Camera.from_focal(width, height, f), "exif"
    return Camera.from_fov(width, height, DEFAULT_FOV_DEG), "default"
