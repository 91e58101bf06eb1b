"""Reading PCD point clouds (ascii, binary and binary_compressed) through ``pypcd4``.

``pypcd4`` parses the header and decompresses LZF; what is added here is what a dataset loader
needs on top: fields looked up by name (only x, y, z are required; intensity defaults to 0),
a check that the file holds as many points as its header promises (a truncated binary file
otherwise reads short without complaint), non-finite points dropped and counted, and a cloud
without any finite point rejected (it would otherwise become a record that looks like an empty
room).

The header is checked against the file's size before ``pypcd4`` reads the points: it allocates
what the header claims (``POINTS``, the LZF uncompressed size, ``COUNT``), so a corrupt header
would otherwise cost gigabytes or minutes instead of an error.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO, NamedTuple

import numpy as np

from egonemo.errors import DataError

MAX_VALUES_PER_POINT = 1024
"""Most values (fields times their COUNT) a point may have; real clouds have 4 to 10."""
MAX_POINT_BYTES = 2**30
"""Most bytes of point data a header may claim (a JRDB cloud holds about 1 MB)."""
_LZF_MAX_RATIO = 100
"""LZF expands at most ~88×: a 3-byte back reference emits at most 264 bytes."""


class PcdCloud(NamedTuple):
    """The finite points of one PCD file."""

    points: np.ndarray
    """(N, 4) float32 x, y, z, intensity in the file's own frame; N ≥ 1."""
    num_dropped: int
    """Points dropped because a coordinate or the intensity was NaN or infinite."""


def read_pcd(path: Path) -> PcdCloud:
    """Read a PCD file into ``(N, 4)`` float32 x, y, z, intensity.

    Raises :class:`DataError` naming the file for a missing, empty, truncated or corrupt file,
    one without x, y or z fields, and one without a single finite point.
    """
    from pypcd4.pypcd4 import PointCloud

    path = Path(path)
    if not path.is_file():
        raise DataError(f"point cloud {path} does not exist")
    try:
        file_bytes = path.stat().st_size
        if file_bytes == 0:
            raise DataError(f"point cloud {path} is empty (0 bytes); expected a PCD header")
        with path.open("rb") as handle:
            _check_header(handle, file_bytes, path)
        cloud = PointCloud.from_path(path)
    except DataError:
        raise
    except Exception as err:  # pypcd4 raises many kinds (ValueError, lzf, pydantic, OSError)
        raise DataError(f"point cloud {path} is not a readable PCD file: {_one_line(err)}") from err
    fields = tuple(cloud.fields)
    expected = int(cloud.metadata.points)
    data = np.atleast_1d(cloud.pc_data)  # an ascii file of one point reads as a scalar
    if len(data) != expected:
        raise DataError(
            f"point cloud {path} is truncated or corrupt: header says {expected} points, "
            f"file holds {len(data)}"
        )
    points = np.zeros((expected, 4), dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):  # too large for float32: inf, dropped
        for column, name in enumerate(("x", "y", "z")):
            points[:, column] = data[name]
        if "intensity" in fields:
            points[:, 3] = data["intensity"]
    finite = np.isfinite(points).all(axis=1)
    num_finite = int(finite.sum())
    if num_finite == 0:
        raise DataError(
            f"point cloud {path} holds no finite point ({expected} points, "
            f"{expected} of them with a NaN or infinite x, y, z or intensity)"
            if expected
            else f"point cloud {path} holds no points (header POINTS 0)"
        )
    return PcdCloud(points[finite], expected - num_finite)


def _check_header(handle: BinaryIO, file_bytes: int, path: Path) -> None:
    """Parse the header as pypcd4 does and check its claims against the file's size."""
    from pypcd4.pypcd4 import PCD_TYPE_TO_NUMPY_TYPE, Encoding, MetaData

    lines: list[str] = []
    for raw in handle:  # pypcd4's rule: up to 10 header lines, until DATA
        line = raw.decode("utf-8").strip()
        if line.startswith("#") or not line:
            continue
        lines.append(line)
        if line.startswith("DATA") or len(lines) >= 10:
            break
    meta = MetaData.parse_header(lines)
    lengths = {
        "FIELDS": len(meta.fields),
        "SIZE": len(meta.size),
        "TYPE": len(meta.type),
        "COUNT": len(meta.count),
    }
    if len(set(lengths.values())) != 1:
        listed = ", ".join(f"{k} {v}" for k, v in lengths.items())
        raise DataError(f"point cloud {path}: header lists different numbers of entries ({listed})")
    missing = [name for name in ("x", "y", "z") if name not in meta.fields]
    if missing:
        raise DataError(
            f"point cloud {path} lacks field(s) {', '.join(missing)}; "
            f"expected x, y, z (found: {' '.join(meta.fields)})"
        )
    for name, size, kind, count in zip(meta.fields, meta.size, meta.type, meta.count, strict=True):
        if name in ("x", "y", "z", "intensity") and count != 1:
            raise DataError(f"point cloud {path}: field {name} has COUNT {count}; expected 1")
        if (kind, size) not in PCD_TYPE_TO_NUMPY_TYPE:
            raise DataError(
                f"point cloud {path}: field {name} has TYPE {kind} SIZE {size}; expected F 4|8, "
                "U 1|2|4|8 or I 1|2|4|8"
            )
    values = sum(meta.count)
    if values > MAX_VALUES_PER_POINT:
        raise DataError(
            f"point cloud {path}: header COUNT gives {values} values per point "
            f"(at most {MAX_VALUES_PER_POINT} are read)"
        )
    claimed = meta.points * sum(s * c for s, c in zip(meta.size, meta.count, strict=True))
    if claimed > MAX_POINT_BYTES:
        raise DataError(
            f"point cloud {path}: header POINTS {meta.points} means {claimed} bytes of points "
            f"(at most {MAX_POINT_BYTES} are read)"
        )
    remaining = file_bytes - handle.tell()
    if meta.data == Encoding.BINARY and claimed > remaining:
        raise DataError(
            f"point cloud {path} is truncated: header says {meta.points} points "
            f"({claimed} bytes), file holds {remaining} bytes after the header"
        )
    if meta.data in (Encoding.BINARY_COMPRESSED, Encoding.BINARYSCOMPRESSED) and meta.points:
        sizes = handle.read(8)
        if len(sizes) < 8:
            raise DataError(f"point cloud {path} is truncated: no compressed-data sizes")
        compressed, uncompressed = struct.unpack("II", sizes)
        if compressed > remaining - 8:
            raise DataError(
                f"point cloud {path} is truncated: {compressed} compressed bytes announced, "
                f"{remaining - 8} in the file"
            )
        if uncompressed != claimed or uncompressed > _LZF_MAX_RATIO * compressed:
            raise DataError(
                f"point cloud {path} is corrupt: {compressed} compressed bytes announce "
                f"{uncompressed} bytes of points; the header's POINTS {meta.points} need {claimed}"
            )


def _one_line(err: Exception) -> str:
    """A short, one-line description of a parsing error (pydantic's runs to 20 lines)."""
    errors = getattr(err, "errors", None)
    if callable(errors):  # pydantic.ValidationError of pypcd4's MetaData
        try:
            items = list(errors())
        except Exception:
            items = []
        missing = [str(e["loc"][0]).upper() for e in items if e.get("type") == "missing"]
        other = [
            f"{'.'.join(str(p) for p in e['loc']).upper()} {e['msg'].lower()}"
            for e in items
            if e.get("type") != "missing"
        ]
        parts = ([f"header lacks {', '.join(missing)}"] if missing else []) + other[:3]
        if parts:
            return "; ".join(parts)
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text[:200]}" if text else type(err).__name__
