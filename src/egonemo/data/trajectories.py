"""Trajectory CSVs of fixed-site datasets (THÖR, ATC) as motion samples.

Two headerless layouts (a header line, if present, is skipped):

- ``"thor"``: ``time, person_id, x, y, speed, motion_angle`` (NeMo-map's ATC/THÖR files);
- ``"atc_raw"``: ``time, person_id, x, y, z, velocity, motion_angle, facing_angle`` (the raw
  ATC release).

Lengths are metres or millimetres, as the caller states (``unit``); speeds follow per second.
Angles are radians and are wrapped to [0, 2π).

:func:`read_numeric_csv` is the comma-separated reader shared with the CLiFF-map CSVs: numpy's
``loadtxt`` parses, and what is added is a header line recognised by its first cell not being a
number, and errors that name the file and the line.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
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
MAX_TRACK_ID = 2**53
"""Track ids are read as float64, which holds integers exactly only below this."""


@dataclass(frozen=True)
class NumericCsv:
    """The numbers of a comma-separated file, with its header line if it had one."""

    path: Path
    names: tuple[str, ...] | None
    """Lower-cased, stripped header cells; None when the first line holds numbers."""
    values: np.ndarray
    """(N, C) float64, one row per data line (blank and ``#`` comment lines skipped)."""
    text: str
    """The file's text (to find the line of a row for an error message)."""

    def line_of_row(self, row: int) -> int:
        """The 1-based line number of data row ``row`` in the file."""
        seen = -1
        for number, line in enumerate(self.text.split("\n"), start=1):
            if number == 1 and self.names is not None:
                continue
            if line.split("#", 1)[0].strip():
                seen += 1
                if seen == row:
                    return number
        return -1

    def check_finite(self, columns: dict[str, int], what: str) -> None:
        """Raise :class:`DataError` naming the line and column of the first non-finite value
        among ``columns`` (name → index)."""
        for name, index in columns.items():
            bad = ~np.isfinite(self.values[:, index])
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise DataError(
                    f"{what} {self.path} line {self.line_of_row(row)}: {name} is "
                    f"{self.values[row, index]}; expected a finite number"
                )


def read_numeric_csv(path: Path, what: str) -> NumericCsv:
    """A comma-separated file of numbers, skipping one header line if present.

    ``what`` names the kind of file in messages (``CLiFF-map``, ``trajectory CSV``). Raises
    :class:`DataError` naming the file for one that cannot be read, is not UTF-8, or holds
    something other than rows of equally many numbers.
    """
    path = Path(path)
    try:
        # Universal newlines, as open() reads text: one rule for loadtxt and the line numbers.
        text = path.read_bytes().decode("utf-8-sig").replace("\r\n", "\n").replace("\r", "\n")
    except OSError as err:
        raise DataError(f"cannot read {what} {path}: {err.strerror}") from err
    except UnicodeDecodeError as err:
        raise DataError(
            f"{what} {path} is not UTF-8 text ({err.reason} at byte {err.start})"
        ) from err
    first = text.split("\n", 1)[0]
    cells = [c.strip().lower() for c in first.split(",")]
    try:
        [float(c) for c in cells]
        names = None
    except ValueError:
        names = tuple(cells)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            values = np.loadtxt(
                io.StringIO(text), delimiter=",", skiprows=int(names is not None), ndmin=2
            )
    except ValueError as err:
        problem = " ".join(str(err).split())[:300]
        raise DataError(f"{what} {path}: expected comma-separated numbers ({problem})") from err
    return NumericCsv(path, names, values, text)


def load_trajectory_csv(path: str | Path, unit: str, layout: str = "thor") -> np.ndarray:
    """Motion samples (``MOTION_SAMPLE_DTYPE``) of a trajectory CSV; ``unit`` is ``m`` or ``mm``.

    Raises :class:`DataError` naming the file (and line) for an unreadable or empty file, too
    few columns, a non-finite value or a track id that is not a non-negative integer.
    """
    if unit not in UNITS:
        raise ValueError(f"unit must be 'm' or 'mm', got {unit!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    spec = LAYOUTS[layout]
    csv = read_numeric_csv(Path(path), "trajectory CSV")
    table = csv.values
    if len(table) == 0:
        raise DataError(f"trajectory CSV {csv.path} has no rows")
    if table.shape[1] < spec["columns"]:
        raise DataError(
            f"trajectory CSV {csv.path}: expected {spec['columns']} columns ({layout} layout), "
            f"found {table.shape[1]}"
        )
    names = {"t": "time", "id": "person_id", "x": "x", "y": "y", "speed": "speed", "angle": "angle"}
    csv.check_finite({names[k]: spec[k] for k in names}, "trajectory CSV")
    ids = table[:, spec["id"]]
    bad = (ids < 0) | (ids >= MAX_TRACK_ID) | (ids != np.round(ids))
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise DataError(
            f"trajectory CSV {csv.path} line {csv.line_of_row(row)}: person_id {ids[row]} is "
            f"not an integer 0 <= id < 2**53"
        )
    scale = UNITS[unit]
    out = np.zeros(len(table), MOTION_SAMPLE_DTYPE)
    out["t_s"] = table[:, spec["t"]]
    out["track_id"] = ids.astype(np.int64)
    out["x"] = table[:, spec["x"]] * scale
    out["y"] = table[:, spec["y"]] * scale
    out["speed_mps"] = table[:, spec["speed"]] * scale
    out["heading_rad"] = wrap_angle(table[:, spec["angle"]])
    return out
