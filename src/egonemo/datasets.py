"""``--data`` for every command: a preprocessed cache, or a raw dataset preprocessed on demand.

A folder holding ``manifest.json`` is a cache (``egonemo preprocess`` writes one); anything
else is read as a raw dataset (JRDB or SiT layout; the synthetic world writes JRDB) and brought
into a cache first. Preprocessing skips what is already current, so passing the same raw folder
again costs only the file-stamp checks.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any

from egonemo.data.cache import MANIFEST_NAME
from egonemo.errors import EgonemoError
from egonemo.paths import cache_dir


def is_cache(path: Path) -> bool:
    """Whether ``path`` is a preprocessed cache (rather than a raw dataset)."""
    return (path / MANIFEST_NAME).is_file()


def default_cache_for(data: Path) -> Path:
    """Where a raw dataset's cache goes by default: the user cache folder, keyed by its path."""
    key = hashlib.sha256(str(data.resolve()).encode()).hexdigest()[:12]
    return cache_dir() / f"{data.resolve().name}-{key}"


def ensure_cache(
    data: str | Path,
    cache: str | Path | None = None,
    scan_every: int | None = None,
    workers: int = 1,
    progress: bool = True,
) -> Path:
    """The cache to read: ``data`` itself, or ``data`` preprocessed into ``cache``."""
    from egonemo.data.preprocess import PreprocessConfig, preprocess

    source = Path(data)
    if not str(data):
        raise EgonemoError("no data: pass --data DIR (a dataset or a preprocess cache)")
    if not source.exists():
        raise EgonemoError(f"--data {source} does not exist")
    if is_cache(source):
        return source
    target = Path(cache) if cache is not None else default_cache_for(source)
    cfg = PreprocessConfig()
    if scan_every is not None:
        cfg = dataclasses.replace(
            cfg, records=dataclasses.replace(cfg.records, scan_every=scan_every)
        )
    summary = preprocess(
        source,
        target,
        cfg,
        workers=workers,
        progress=progress,
        on_wait=lambda lock: print(f"waiting for another preprocess of {target} ({lock})"),
    )
    print(
        f"cache {target}: {summary.num_records} scans, {summary.num_samples} motion samples "
        f"({len(summary.processed)} sequences processed, {len(summary.skipped)} current, "
        f"{len(summary.failed)} failed, {len(summary.warnings)} warnings)"
    )
    return target


def scan_of_frame(data: str | Path, sequence: str, frame: int) -> tuple[Any, int]:
    """The loaded sequence and the index of its scan at dataset frame ``frame``.

    Clouds may exist only every n-th frame (the synthetic world writes every 20th); a frame
    without one is an error that names the nearest frames that have one.
    """
    import numpy as np

    from egonemo.data.jrdb import load_sequence

    seq = load_sequence(Path(data), sequence)
    hits = np.flatnonzero(seq.frame_ids == frame)
    if len(hits) == 0:
        nearest = seq.frame_ids[np.argsort(np.abs(seq.frame_ids - frame))[:3]]
        raise EgonemoError(
            f"sequence {sequence} has no point cloud at frame {frame}; nearest frames with "
            f"one: {', '.join(str(int(f)) for f in sorted(nearest))}"
        )
    return seq, int(hits[0])
