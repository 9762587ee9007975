"""Person colours: a palette of well-separated mesh colours and parsing of colour flags.

Colours are RGB tuples of floats in ``[0, 1]``; :func:`to_bgr255` gives OpenCV's BGR bytes.
"""

from __future__ import annotations

from smplify.errors import ConfigError

__all__ = ["PALETTE", "NAMED_COLORS", "person_color", "parse_color", "to_bgr255", "RGB"]

RGB = tuple[float, float, float]


def _hex(h: str) -> RGB:
    h = h.lstrip("#")
    return (int(h[0:2], 16) / 255.0, int(h[2:4], 16) / 255.0, int(h[4:6], 16) / 255.0)


#: Default per-person mesh colours (light, saturated enough to read over photos, distinct from
#: skin tones and from each other): sky blue, coral, mint, gold, lavender, teal, pink, lime.
PALETTE: tuple[RGB, ...] = tuple(_hex(h) for h in (
    "#5aa9e6", "#ff7f6b", "#6fd6a0", "#f2c14e", "#a98be8", "#3fc1c9", "#f78fb3", "#b5d65a",
))

NAMED_COLORS: dict[str, RGB] = {
    "blue": _hex("#5aa9e6"), "coral": _hex("#ff7f6b"), "red": _hex("#e84a4a"),
    "green": _hex("#6fd6a0"), "gold": _hex("#f2c14e"), "yellow": _hex("#f7e463"),
    "purple": _hex("#a98be8"), "teal": _hex("#3fc1c9"), "pink": _hex("#f78fb3"),
    "lime": _hex("#b5d65a"), "white": (1.0, 1.0, 1.0), "grey": (0.7, 0.7, 0.7),
    "gray": (0.7, 0.7, 0.7), "orange": _hex("#f59e42"), "black": (0.1, 0.1, 0.1),
}


def person_color(index: int, colors: tuple[RGB, ...] | None = None) -> RGB:
    """Colour of person ``index`` (or track id): cycles through ``colors`` (default :data:`PALETTE`).

    >>> person_color(0) == PALETTE[0], person_color(len(PALETTE)) == PALETTE[0]
    (True, True)
    """
    pal = colors or PALETTE
    return pal[int(index) % len(pal)]


def parse_color(text: str) -> RGB:
    """Parse ``"#rrggbb"``, ``"rrggbb"``, ``"r,g,b"`` (0-255) or a name of :data:`NAMED_COLORS`.

    >>> parse_color("#ff0000"), parse_color("0,255,0")
    ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))

    Raises:
        ConfigError: for anything else (the message lists the accepted forms).
    """
    t = text.strip().lower()
    if t in NAMED_COLORS:
        return NAMED_COLORS[t]
    try:
        if "," in t:
            parts = [float(v) for v in t.split(",")]
            if len(parts) == 3 and all(0 <= v <= 255 for v in parts):
                return (parts[0] / 255.0, parts[1] / 255.0, parts[2] / 255.0)
        else:
            h = t.lstrip("#")
            if len(h) == 6:
                return _hex(h)
    except ValueError:
        pass
    raise ConfigError(f"unknown colour {text!r}: use #rrggbb, r,g,b (0-255) or one of "
                      f"{', '.join(sorted(NAMED_COLORS))}")


def to_bgr255(rgb: RGB) -> tuple[int, int, int]:
    """``(r, g, b)`` floats in [0, 1] -> OpenCV ``(b, g, r)`` ints in [0, 255]."""
    r, g, b = (int(round(255 * min(max(c, 0.0), 1.0))) for c in rgb)
    return (b, g, r)
