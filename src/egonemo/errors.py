"""Exceptions a user can act on: each message names the file, frame or field at fault."""

from __future__ import annotations


class EgonemoError(Exception):
    """Base class of the errors egonemo raises for bad input or settings."""


class DataError(EgonemoError, ValueError):
    """A dataset file that is missing, corrupt or not in the expected format."""


class CheckpointError(EgonemoError, ValueError):
    """A checkpoint file that is missing, corrupt or not an egonemo checkpoint."""
