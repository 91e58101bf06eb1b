"""The on-disk cache of scan records: one shard per sequence and a manifest.

A shard is one uncompressed ``.npz`` file holding a sequence's records as concatenated arrays
with offsets (``points`` with ``points_offsets``, the ``sample_*`` arrays with
``sample_offsets``) and stacked maps. Uncompressed members of a zip file are stored
contiguously, so :class:`Shard` memory-maps each array in place: opening a shard reads only the
headers, and a record reads only its own rows. Shards and the manifest are written through a
temporary file and a rename (``atomic_write_bytes``), so a reader never sees half a shard.

The manifest (``manifest.json``) records the dataset folder the cache was made from and, per
sequence, its shard with the shard's size and SHA-256, its split, the config hash it was made
with and the stamps (size, mtime_ns) of its source files, which is how a rerun knows what is
current. Each shard also carries the config hash it was made with, so a shard that does not
belong to its manifest entry (written by another run, truncated, edited) is found and rebuilt
rather than trusted (:func:`shard_problem`).

One preprocess at a time writes a cache: :func:`cache_lock` holds ``.lock`` in the cache folder
(the ``filelock`` package, an OS-level lock that is released when its process dies, so a killed
run leaves no stale lock behind).
"""

from __future__ import annotations

import hashlib
import io
import json
import struct
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock, Timeout

from egonemo.config import atomic_write_bytes, atomic_write_text
from egonemo.data.records import ScanRecord
from egonemo.errors import DataError

MANIFEST_NAME = "manifest.json"
MANIFEST_VERSION = 2
LOCK_NAME = ".lock"

_PER_RECORD = (
    "frame_id",
    "t_s",
    "world_T_base",
    "ground_z_m",
    "frequency",
    "visibility",
    "occupancy",
)
_SAMPLE_FIELDS = (
    "sample_xy",
    "sample_speed_mps",
    "sample_heading_rad",
    "sample_t_s",
    "sample_track_id",
)


def shard_bytes(sequence: str, records: list[ScanRecord], config_hash: str = "") -> bytes:
    """The ``.npz`` bytes of a sequence's records (made with the config of ``config_hash``)."""
    arrays: dict[str, np.ndarray] = {"sequence": np.array(sequence)}
    arrays["config_hash"] = np.array(config_hash)
    arrays["frame_id"] = np.array([r.frame_id for r in records], dtype=np.int64)
    arrays["t_s"] = np.array([r.t_s for r in records], dtype=np.float64)
    arrays["world_T_base"] = np.stack([r.world_T_base for r in records]).astype(np.float64)
    arrays["ground_z_m"] = np.array([r.ground_z_m for r in records], dtype=np.float64)
    for name in ("frequency", "visibility", "occupancy"):
        arrays[name] = np.stack([getattr(r, name) for r in records])
    arrays["points"] = np.concatenate([r.points for r in records]).astype(np.float32)
    arrays["points_offsets"] = np.cumsum([0] + [len(r.points) for r in records]).astype(np.int64)
    for name in _SAMPLE_FIELDS:
        arrays[name] = np.concatenate([getattr(r, name) for r in records])
    arrays["sample_offsets"] = np.cumsum([0] + [len(r.sample_xy) for r in records]).astype(np.int64)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    return buffer.getvalue()


def write_shard(
    path: Path, sequence: str, records: list[ScanRecord], config_hash: str = ""
) -> tuple[int, str]:
    """Write a shard atomically (a temporary file renamed into place); its size and SHA-256."""
    data = shard_bytes(sequence, records, config_hash)
    atomic_write_bytes(path, data)
    return len(data), hashlib.sha256(data).hexdigest()


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:  # hashlib.file_digest needs Python 3.11
        while chunk := handle.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def memmap_npz(path: Path) -> dict[str, np.ndarray]:
    """Arrays of an uncompressed ``.npz``, memory-mapped in place (read-only)."""
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as zf, open(path, "rb") as handle:
            for info in zf.infolist():
                name = info.filename.removesuffix(".npy")
                if info.compress_type != zipfile.ZIP_STORED:
                    arrays[name] = np.load(zf.open(info), allow_pickle=False)
                    continue
                handle.seek(info.header_offset)
                local = handle.read(30)
                name_len, extra_len = struct.unpack("<HH", local[26:30])
                handle.seek(info.header_offset + 30 + name_len + extra_len)
                version = np.lib.format.read_magic(handle)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(handle)
                else:
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(handle)
                if dtype.hasobject:
                    raise DataError(f"shard {path}: member {name} holds Python objects")
                count = int(np.prod(shape))
                if count == 0 or dtype.itemsize == 0:
                    arrays[name] = np.zeros(shape, dtype)
                else:
                    arrays[name] = np.memmap(
                        path,
                        dtype=dtype,
                        mode="r",
                        offset=handle.tell(),
                        shape=shape,
                        order="F" if fortran else "C",
                    )
    except (OSError, zipfile.BadZipFile, ValueError, struct.error) as err:
        raise DataError(f"shard {path} is unreadable: {err}") from err
    return arrays


class Shard:
    """The records of one sequence, read lazily from a memory-mapped shard."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._a = memmap_npz(self.path)
        try:
            self.sequence = str(self._a["sequence"])
            self.config_hash = str(self._a["config_hash"]) if "config_hash" in self._a else ""
            missing = [
                n for n in ("frame_id", "points_offsets", "sample_offsets") if n not in self._a
            ]
        except (OSError, ValueError) as err:
            raise DataError(f"shard {path} is unreadable: {err}") from err
        if missing:
            raise DataError(f"shard {path} lacks the member(s) {', '.join(missing)}")

    def __len__(self) -> int:
        return len(self._a["frame_id"])

    def record(self, j: int) -> ScanRecord:
        """Record ``j`` (arrays are read-only views into the file)."""
        a = self._a
        p0, p1 = int(a["points_offsets"][j]), int(a["points_offsets"][j + 1])
        s0, s1 = int(a["sample_offsets"][j]), int(a["sample_offsets"][j + 1])
        samples = {name: a[name][s0:s1] for name in _SAMPLE_FIELDS}
        return ScanRecord(
            sequence=self.sequence,
            frame_id=int(a["frame_id"][j]),
            t_s=float(a["t_s"][j]),
            world_T_base=np.asarray(a["world_T_base"][j]),
            points=a["points"][p0:p1],
            frequency=a["frequency"][j],
            visibility=a["visibility"][j],
            occupancy=a["occupancy"][j],
            ground_z_m=float(a["ground_z_m"][j]),
            **samples,
        )


# --------------------------------------------------------------------------- manifest


@dataclass
class ManifestEntry:
    """What the manifest says about one sequence."""

    dataset: str
    split: str
    shard: str | None
    """Shard path relative to the cache folder (None when the sequence failed)."""
    config_hash: str
    sources: dict[str, list[int] | None]
    """Source file -> [size, mtime_ns] (None for an expected file that was absent)."""
    shard_size: int | None = None
    """Bytes of the shard as written."""
    shard_sha256: str | None = None
    """SHA-256 of the shard as written."""
    num_records: int = 0
    num_samples: int = 0
    num_dropped_points: int = 0
    num_single_frame_tracks: int = 0
    warnings: tuple[str, ...] = ()
    error: str | None = None


def file_stamps(paths: list[Path]) -> dict[str, list[int] | None]:
    """``{path: [size, mtime_ns]}``, None where a file does not exist."""
    stamps: dict[str, list[int] | None] = {}
    for p in paths:
        try:
            st = p.stat()
            stamps[str(p)] = [st.st_size, st.st_mtime_ns]
        except FileNotFoundError:
            stamps[str(p)] = None
    return stamps


def read_manifest(cache: Path) -> dict[str, ManifestEntry]:
    """Entries of ``cache/manifest.json`` by sequence key (empty when there is none)."""
    return load_manifest(cache)[0]


def load_manifest(cache: Path) -> tuple[dict[str, ManifestEntry], str | None]:
    """The manifest's entries by sequence key, and the dataset folder (absolute) the cache was
    made from (None when it does not say); empty and None when there is no manifest."""
    raw = _read_manifest_json(Path(cache))
    if raw is None:
        return {}, None
    path = Path(cache) / MANIFEST_NAME
    try:
        entries = {
            key: ManifestEntry(**{**entry, "warnings": tuple(entry.get("warnings", ()))})
            for key, entry in raw["sequences"].items()
        }
    except (KeyError, TypeError, AttributeError) as err:
        raise DataError(f"cache manifest {path} is damaged ({err}); delete it to rebuild") from err
    source = raw.get("data")
    return entries, source if isinstance(source, str) else None


def _read_manifest_json(cache: Path) -> dict[str, Any] | None:
    path = cache / MANIFEST_NAME
    if not path.is_file():
        return None
    try:
        raw: Any = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(f"cache manifest {path} is damaged ({err}); delete it to rebuild") from err
    if not isinstance(raw, dict):
        raise DataError(f"cache manifest {path} is damaged (not a JSON object); delete it")
    if raw.get("version") != MANIFEST_VERSION:  # an older layout: rebuilt from scratch
        return None
    return raw


def write_manifest(
    cache: Path,
    config_hash: str,
    config: dict[str, Any],
    entries: dict[str, ManifestEntry],
    data: str | None = None,
) -> None:
    """Write ``cache/manifest.json`` atomically (``data``: the dataset folder it was made from)."""
    body = {
        "version": MANIFEST_VERSION,
        "data": data,
        "config_hash": config_hash,
        "config": config,
        "sequences": {
            key: {**e.__dict__, "warnings": list(e.warnings)} for key, e in sorted(entries.items())
        },
    }
    atomic_write_text(Path(cache) / MANIFEST_NAME, json.dumps(body, indent=1) + "\n")


def shard_problem(cache: Path, entry: ManifestEntry) -> str | None:
    """Why an entry's shard cannot be trusted (missing, resized, changed, another config's), or
    None when it is the shard the entry describes. Reads the whole shard once (SHA-256)."""
    if entry.shard is None:
        return None
    path = Path(cache) / entry.shard
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return f"shard {path} is missing"
    if entry.shard_size is None or entry.shard_sha256 is None:
        return f"shard {path} has no size and hash in the manifest"
    if size != entry.shard_size:
        return f"shard {path} has {size} bytes, the manifest says {entry.shard_size}"
    if file_sha256(path) != entry.shard_sha256:
        return f"shard {path} differs from the one written (SHA-256 mismatch)"
    try:
        made_with = Shard(path).config_hash
    except DataError as err:
        return str(err)
    if made_with != entry.config_hash:
        return f"shard {path} was made with config {made_with}, its entry says {entry.config_hash}"
    return None


@contextmanager
def cache_lock(
    cache: Path, on_wait: Callable[[Path], None] | None = None, timeout_s: float = -1
) -> Iterator[None]:
    """Hold the cache's write lock; ``on_wait`` is told when another process holds it.

    ``timeout_s`` < 0 waits as long as it takes; otherwise a DataError after that long.
    """
    cache = Path(cache)
    cache.mkdir(parents=True, exist_ok=True)
    lock = FileLock(cache / LOCK_NAME)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        if on_wait is not None:
            on_wait(cache / LOCK_NAME)
        try:
            lock.acquire(timeout=timeout_s)
        except Timeout as err:
            raise DataError(
                f"cache {cache} is being written by another process (lock {cache / LOCK_NAME} "
                f"held for over {timeout_s:g} s)"
            ) from err
    try:
        yield
    finally:
        lock.release()
