"""Finished cells of a benchmark, kept on disk so that a rerun does only what changed.

A *cell* is one unit of work with its result: a method scored on a split, a baseline fitted
and scored per place, a trajectory table. Its key is everything its result depends on (the
settings, the data's identity, the checkpoint's identity); the result is stored as JSON next
to the key's hash, written atomically. A rerun with the same key reads the result back; a
changed setting, a rebuilt cache or a retrained checkpoint recomputes that cell only.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from egonemo.config import atomic_write_text

Row = dict[str, Any]
"""One result row: ``method``, ``split``, ``seed`` and metric values (JSON numbers or None)."""


def file_identity(path: str | Path) -> dict[str, Any]:
    """What identifies a file's content for a cell key: its path, size and modification time."""
    st = Path(path).stat()
    return {"path": str(Path(path).resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def manifest_id(cache: Path) -> str:
    """What identifies a cache's content for a key: a hash of its manifest."""
    return hashlib.sha256((Path(cache) / "manifest.json").read_bytes()).hexdigest()[:16]


def key_hash(key: Any) -> str:
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class CellStore:
    """Results of finished cells under ``root/cells``, one JSON file per cell."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root) / "cells"
        self.reused: list[str] = []
        self.computed: list[str] = []

    def path(self, name: str) -> Path:
        return self.root / (re.sub(r"[^A-Za-z0-9._-]+", "_", name) + ".json")

    def get(self, name: str, key: Any) -> list[Row] | None:
        """The stored rows of cell ``name`` if it finished with this key, else None."""
        path = self.path(name)
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            return None  # a damaged cell is recomputed
        if not isinstance(data, dict) or data.get("key_hash") != key_hash(key):
            return None
        rows = data.get("rows")
        return rows if isinstance(rows, list) else None

    def cell(self, name: str, key: Any, compute: Callable[[], list[Row]]) -> list[Row]:
        """The rows of cell ``name``: stored ones when its key is unchanged, else computed."""
        rows = self.get(name, key)
        if rows is not None:
            self.reused.append(name)
            return rows
        start = time.perf_counter()
        rows = compute()
        record = {
            "name": name,
            "key_hash": key_hash(key),
            "key": key,
            "seconds": round(time.perf_counter() - start, 1),
            "rows": rows,
        }
        path = self.path(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(record, indent=1, default=str) + "\n")
        self.computed.append(name)
        return rows
