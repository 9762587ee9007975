"""Errors of scan registration (all :class:`~smplify.errors.SmplifyError` subclasses)."""

from __future__ import annotations

from smplify.errors import InputFileError, NoPersonError

__all__ = ["ScanError", "NotAPersonError"]


class ScanError(InputFileError):
    """A scan that cannot be registered as it is: empty, all NaN, a degenerate mesh, a size no
    person has in the units given. The message names the file and the fix."""


class NotAPersonError(NoPersonError):
    """The registration ran but the fit does not explain the scan as a person (a chair, a box):
    most of the scan stays far from the best body found."""
