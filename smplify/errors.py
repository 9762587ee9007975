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
    "NoUsableKeypointsError",
    "EXIT_CODES",
    "ShapeError",
    "OutputError",
    "RenderError",
    "ConfigError",
]


class SmplifyError(Exception):
    """Base class of every error a user can cause and fix.

    ``exit_code`` is the CLI's exit status for it (see :data:`EXIT_CODES`).
    """

    exit_code = 1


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


class NoUsableKeypointsError(NoPersonError):
    """A keypoint file lists people for an image, but none has a usable keypoint (every coordinate
    NaN/inf or every confidence 0): the user handed us people and none can be fitted."""

    exit_code = 3


class ShapeError(SmplifyError):
    """A tensor or array whose shape is not the documented one (says actual vs expected)."""


class OutputError(SmplifyError):
    """An output folder or file that cannot be written."""


class RenderError(SmplifyError):
    """Rendering failed; results already written are kept."""


class ConfigError(SmplifyError):
    """A setting with an unknown name or an invalid value."""


# The CLI's exit statuses (README, "Exit codes").
EXIT_CODES = {
    0: "success (including images in which the detector found nobody: an empty result)",
    1: "a user error (SmplifyError: bad file, setting or output folder), or some images of a batch failed",
    2: "bad command line (unknown flag, missing argument)",
    NoUsableKeypointsError.exit_code: "a --keypoints file lists people but none has a usable keypoint "
                                      "(all NaN or all confidence 0)",
    130: "interrupted (Ctrl-C); results finished so far are kept",
}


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
