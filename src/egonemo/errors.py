"""Exceptions a user can act on: each message names the file, frame or field at fault."""

from __future__ import annotations


class EgonemoError(Exception):
    """Base class of the errors egonemo raises for bad input or settings."""


class DataError(EgonemoError, ValueError):
    """A dataset file that is missing, corrupt or not in the expected format."""


class CheckpointError(EgonemoError, ValueError):
    """A checkpoint file that is missing, corrupt or not an egonemo checkpoint."""


class OutputError(EgonemoError, OSError):
    """An output path that cannot or must not be written (a folder, a read-only file, a folder
    without write permission, a suffix that names no format)."""
