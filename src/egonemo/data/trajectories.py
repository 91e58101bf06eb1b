"""Trajectory CSVs of fixed-site datasets (THÖR, ATC) as motion samples.

Two headerless layouts (a header line, if present, is skipped):

- ``"thor"``: ``time, person_id, x, y, speed, motion_angle`` (NeMo-map's ATC/THÖR files);
- ``"atc_raw"``: ``time, person_id, x, y, z, velocity, motion_angle, facing_angle`` (the raw
  ATC release).

Lengths are metres or millimetres, as the caller states (``unit``); speeds follow per second.
Angles are radians and are wrapped to [0, 2π).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egonemo.data.motion import MOTION_SAMPLE_DTYPE
from egonemo.errors import DataError
from egonemo.geometry import wrap_angle

LAYOUTS = {
    "thor": {"columns": 6, "t": 0, "id": 1, "x": 2, "y": 3, "speed": 4, "angle": 5},
    "atc_raw": {"columns": 8, "t": 0, "id": 1, "x": 2, "y": 3, "speed": 5, "angle": 6},
}
UNITS = {"m": 1.0, "mm": 1e-3}


def load_trajectory_csv(path: str | Path, unit: str, layout: str = "thor") -> np.ndarray:
    """Motion samples (``MOTION_SAMPLE_DTYPE``) of a trajectory CSV; ``unit`` is ``m`` or ``mm``."""
    if unit not in UNITS:
        raise ValueError(f"unit must be 'm' or 'mm', got {unit!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    spec = LAYOUTS[layout]
    path = Path(path)
    table = _read_numeric_csv(path, spec["columns"])
    scale = UNITS[unit]
    out = np.zeros(len(table), MOTION_SAMPLE_DTYPE)
    out["t_s"] = table[:, spec["t"]]
    out["track_id"] = table[:, spec["id"]].astype(np.int64)
    out["x"] = table[:, spec["x"]] * scale
    out["y"] = table[:, spec["y"]] * scale
    out["speed_mps"] = table[:, spec["speed"]] * scale
    out["heading_rad"] = wrap_angle(table[:, spec["angle"]])
    return out


def _read_numeric_csv(path: Path, min_columns: int) -> np.ndarray:
    """Rows of a comma-separated numeric file, skipping one header line if present."""
    try:
        with path.open() as handle:
            first = handle.readline()
    except OSError as err:
        raise DataError(f"cannot read {path}: {err.strerror}") from err
    try:
        [float(v) for v in first.split(",")]
        skip = 0
    except ValueError:
        skip = 1
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
    except ValueError as err:
        raise DataError(f"{path}: expected comma-separated numbers ({err})") from err
    if len(table) and table.shape[1] < min_columns:
        raise DataError(f"{path}: expected {min_columns} columns, found {table.shape[1]}")
    if not np.isfinite(table).all():
        bad = int(np.flatnonzero(~np.isfinite(table).all(axis=1))[0]) + 1 + skip
        raise DataError(f"{path}: line {bad} holds a non-finite value")
    return table
