"""Where a command writes its result: checked before the work, in a format its name says.

A command that runs a model for seconds and then cannot write its file has wasted the user's
time, and one that silently replaces a read-only file has destroyed something. So every
command that writes a user-named file calls :func:`check_output` first, before it loads a
model or reads data, and writes through :func:`egonemo.config.atomic_write_bytes` (a temporary
file in the same folder and a rename: a reader never sees half a file, and a file that is
replaced keeps its permission bits). :func:`check_output` refuses, with an
:class:`~egonemo.errors.OutputError` that names the path:

- a path that is a folder;
- an existing file without write permission (checked on the mode bits as well as with
  ``os.access``, which says yes to root for every file): it is never replaced;
- a folder that does not exist and cannot be made, or in which no file can be created (tried
  for real with a temporary file, which is removed at once: permissions, read-only file
  systems and full quotas all show up);
- a suffix that names no format the command writes (:func:`format_of`).
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path

from egonemo.errors import OutputError

MAP_FORMATS: Mapping[str, str] = {".csv": "csv", ".npz": "npz", ".json": "json"}
"""Suffix → format of a map of dynamics (``egonemo estimate``): CLiFF-map CSV rows, NumPy
arrays, or JSON."""

PLOT_FORMATS: Mapping[str, str] = {".png": "png", ".pdf": "pdf", ".svg": "svg"}
"""Suffix → format of a picture (``egonemo plot``)."""


def format_of(path: Path, formats: Mapping[str, str], override: str | None = None) -> str:
    """The format ``path``'s suffix names among ``formats`` (suffix → name), or ``override``
    (one of those names) when given; raises :class:`OutputError` otherwise."""
    names = list(dict.fromkeys(formats.values()))
    if override is not None:
        if override not in names:
            raise OutputError(f"format {override!r}: expected one of {', '.join(names)}")
        return override
    found = formats.get(path.suffix.lower())
    if found is None:
        shown = path.suffix or "(none)"
        raise OutputError(
            f"{path}: its suffix {shown} names no format written here; expected one of "
            f"{', '.join(formats)}"
        )
    return found


def check_output(path: str | os.PathLike[str]) -> Path:
    """Raise :class:`OutputError` unless a file can be written at ``path`` (see the module
    docstring); returns the path. Creates missing parent folders, as the write would."""
    target = Path(path)
    if target.is_dir():
        raise OutputError(f"{target} is a folder; give a file name")
    if target.exists() and not _writable_file(target):
        raise OutputError(
            f"{target} is read-only and is not replaced; remove it or choose another name"
        )
    folder = target.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=f".{target.name}.", suffix=".probe")
    except OSError as err:
        raise OutputError(
            f"cannot write {target}: the folder {folder} cannot be written ({err.strerror})"
        ) from err
    os.close(fd)
    os.unlink(probe)
    return target


def _writable_file(path: Path) -> bool:
    mode = path.stat().st_mode
    has_write_bit = bool(mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    return has_write_bit and os.access(path, os.W_OK)
