"""Reading PCD point clouds (ascii, binary and binary_compressed) through ``pypcd4``.

``pypcd4`` parses the header and decompresses LZF; what is added here is what a dataset loader
needs on top: fields looked up by name (only x, y, z are required; intensity defaults to 0),
a check that the file holds as many points as its header promises (a truncated binary file
otherwise reads short without complaint), and non-finite points dropped and counted.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from egonemo.errors import DataError


class PcdCloud(NamedTuple):
    """The finite points of one PCD file."""

    points: np.ndarray
    """(N, 4) float32 x, y, z, intensity in the file's own frame."""
    num_dropped: int
    """Points dropped because a coordinate or the intensity was NaN or infinite."""


def read_pcd(path: Path) -> PcdCloud:
    """Read a PCD file into ``(N, 4)`` float32 x, y, z, intensity.

    Raises :class:`DataError` naming the file for a missing, truncated or corrupt file, or one
    without x, y or z fields.
    """
    from pypcd4.pypcd4 import PointCloud

    path = Path(path)
    if not path.is_file():
        raise DataError(f"point cloud {path} does not exist")
    try:
        cloud = PointCloud.from_path(path)
    except Exception as err:  # pypcd4 raises many kinds (ValueError, lzf, pydantic, OSError)
        raise DataError(f"point cloud {path} is not a readable PCD file: {err}") from err
    fields = tuple(cloud.fields)
    missing = [name for name in ("x", "y", "z") if name not in fields]
    if missing:
        raise DataError(
            f"point cloud {path} lacks field(s) {', '.join(missing)}; "
            f"expected x, y, z (found: {' '.join(fields)})"
        )
    expected = int(cloud.metadata.points)
    data = cloud.pc_data
    if len(data) != expected:
        raise DataError(
            f"point cloud {path} is truncated: header says {expected} points, "
            f"file holds {len(data)}"
        )
    points = np.zeros((expected, 4), dtype=np.float32)
    for column, name in enumerate(("x", "y", "z")):
        points[:, column] = data[name]
    if "intensity" in fields:
        points[:, 3] = data["intensity"]
    finite = np.isfinite(points).all(axis=1)
    return PcdCloud(points[finite], int(expected - finite.sum()))
