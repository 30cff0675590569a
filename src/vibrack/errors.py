"""Typed errors.  Each carries a machine-readable ``reason`` and a message saying
what the user can do about it; command-line tools print them as one line."""

from __future__ import annotations


class VibrackError(Exception):
    """Base class: ``reason`` is a short snake_case code, ``str(err)`` a user message."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class GeometryDegenerate(VibrackError):
    """The keypoints do not determine the quantity asked for (a reported failure)."""


class InputFormatError(VibrackError):
    """A keypoints / segments record is malformed."""
