"""Errors a user can cause, each with a message that names the file, the value and the fix.

The CLI catches :class:`SmplifyError` once in ``main()`` and prints its message on one line.
Library code raises the most specific subclass; never ``assert`` or ``print`` for user input.
"""

from __future__ import annotations

__all__ = [
    "SmplifyError",
    "InputFileError",
    "ModelFileError",
    "KeypointFormatError",
    "LayoutError",
    "NoPersonError",
    "NotEnoughKeypointsError",
    "ShapeError",
    "OutputError",
    "RenderError",
    "ConfigError",
]


class SmplifyError(Exception):
    """Base class of every error a user can cause and fix."""


class InputFileError(SmplifyError):
    """A missing, unreadable or corrupt input file (image, video, keypoint file)."""


class ModelFileError(SmplifyError):
    """A body-model or weight file that is missing, corrupt or of the wrong kind."""


class KeypointFormatError(SmplifyError):
    """Keypoint data (JSON, CSV, NPY) whose structure is not what its format requires."""


class LayoutError(SmplifyError):
    """An unknown keypoint layout name, or keypoints that do not match their layout."""


class NoPersonError(SmplifyError):
    """No person was found where one was required."""


class NotEnoughKeypointsError(SmplifyError):
    """Too few usable keypoints to fit a person."""


class ShapeError(SmplifyError):
    """A tensor or array whose shape is not the documented one (says actual vs expected)."""


class OutputError(SmplifyError):
    """An output folder or file that cannot be written."""


class RenderError(SmplifyError):
    """Rendering failed; results already written are kept."""


class ConfigError(SmplifyError):
    """A setting with an unknown name or an invalid value."""


def check_shape(name: str, shape: tuple[int, ...], expected: tuple[int | None, ...]) -> None:
    """Raise :class:`ShapeError` unless ``shape`` matches ``expected`` (``None`` = any size).

    >>> check_shape("pose", (2, 30, 3), (None, 30, 3))
    >>> check_shape("pose", (2, 3), (None, 30, 3))
    Traceback (most recent call last):
    ...
    smplify.errors.ShapeError: pose has shape (2, 3), expected (B, 30, 3)
    """
    ok = len(shape) == len(expected) and all(e is None or s == e for s, e in zip(shape, expected))
    if not ok:
        want = ", ".join("B" if i == 0 and e is None else ("*" if e is None else str(e))
                         for i, e in enumerate(expected))
        raise ShapeError(f"{name} has shape {tuple(shape)}, expected ({want})")
