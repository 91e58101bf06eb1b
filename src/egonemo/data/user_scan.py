"""A scan as a user has it: one file from their robot, in their sensor's frame.

Three formats: PCD (``.pcd``, any of ascii/binary/binary_compressed, through
:func:`egonemo.data.pcd.read_pcd`), NumPy (``.npy``, ``(N, 3)`` or ``(N, ≥4)`` x, y, z[,
intensity], floats or integers) and KITTI's raw ``.bin`` (little-endian float32 x, y, z,
intensity, 16 bytes a point). The model reads points in the *base frame* of JRDB's robot: x
forward, y left, z up, the floor about :data:`NOMINAL_BASE_HEIGHT_M` below the origin.
:func:`read_scan` takes a user's cloud there with either a 4 × 4 ``base_T_sensor`` or, for a
level sensor, its height above the floor (:func:`base_T_sensor_from`, :func:`to_base_frame`).

The array checks that the estimator shares (shape, no-return rows, units, crop; the floor's
height is checked where the model reads the scan) are :mod:`egonemo.data.scan_checks`. What is
checked here is what only the file tells. A KITTI ``.bin`` has no header, so two common
mistakes read without error: a float64 file (8-byte values) read as float32 gives values no
LiDAR measures (beyond :data:`MAX_ABS_VALUE` or below :data:`MIN_ABS_VALUE` in magnitude, NaNs),
and an x, y, z-only float32 file (12 bytes a point) whose length divides by 16 reads as x, y, z,
intensity with the columns rotated: then every column holds x, y and z values in equal shares,
so the "intensity" takes negative values and, like the "z", spreads like x and y
(:func:`looks_like_xyz_only`). A genuine scan's intensity is non-negative (0–1 in KITTI, 0–255
or more elsewhere) and its z spreads less than its x and y.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from egonemo.data.scan_checks import (
    MIN_POINTS_FOR_STATISTICS,
    check_points,
    check_shape,
    drop_no_returns,
    sample_step,
)
from egonemo.data.scan_checks import NOMINAL_BASE_HEIGHT_M as NOMINAL_BASE_HEIGHT_M
from egonemo.errors import DataError

SCAN_SUFFIXES = (".pcd", ".npy", ".bin")

KITTI_POINT_BYTES = 16
"""Bytes of one KITTI point: float32 x, y, z, intensity."""
MAX_ABS_VALUE = 1e6
"""Largest magnitude of a value a LiDAR file holds: coordinates are under 1e3 m and intensities
under 65536 (KITTI's are 0–1). Beyond it, the bytes are not float32 x, y, z, intensity."""
MIN_ABS_VALUE = 1e-10
"""Smallest non-zero magnitude of a value a LiDAR file holds (a coordinate of 1e-10 m is a
rounding error at most); below it, float32 denormals and near-zeros are reinterpreted bytes."""
MAX_JUNK_FRACTION = 0.01
"""Largest share of a ``.bin``'s finite values beyond :data:`MAX_ABS_VALUE` or below
:data:`MIN_ABS_VALUE` before it is refused: a genuine scan has none, a float64 file read as
float32 about a third (the low halves of float64 values are random bit patterns)."""
XYZ_PROFILE_TOLERANCE = 0.15
"""How close (as a share of the coordinates' 10th-to-90th-percentile range) the quantiles of
the "z" and "intensity" columns must come to those of all coordinates for a ``.bin`` to read as
x, y, z-only (:func:`looks_like_xyz_only`). Misread columns agree to a few percent; a genuine
scan's z differs by 30 % or more in the rooms and corridors tried."""
MIN_NEGATIVE_INTENSITY_FRACTION = 0.01
"""Share of negative "intensities" that, with coordinate-like columns, says x, y, z-only: a
genuine intensity is never negative, a misread one about half the time."""
PROFILE_QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)
"""The quantiles compared by :func:`looks_like_xyz_only`."""


def read_scan(
    path: str | os.PathLike[str],
    base_height: float | None = None,
    base_transform: npt.ArrayLike | str | os.PathLike[str] | None = None,
) -> np.ndarray:
    """``(N, 4)`` float32 x, y, z, intensity (metres; intensity 0 where the file has none) of a
    ``.pcd``, ``.npy`` or KITTI ``.bin`` file, in the robot's base frame.

    ``base_height``: the file is in a level sensor's frame (x forward, z up), its origin that
    many metres above the floor. ``base_transform``: the file is in a sensor's frame whose pose
    in the base frame is this ``(4, 4)`` ``base_T_sensor``: an array, or a ``.npy`` or text
    file or 16 numbers as :func:`read_matrix` reads them. Neither: the file is in the base
    frame already.

    Rows (0, 0, 0) (no return) and rows with a non-finite x, y or z are dropped and counted in
    a :class:`~egonemo.data.scan_checks.DroppedPointsWarning`. Raises :class:`DataError`
    naming the file for a missing, unreadable or malformed file (transposed, empty, a float64
    or x, y, z-only ``.bin``), one without a valid point, one in centimetres or millimetres,
    and one with no point in the crop (:func:`~egonemo.data.scan_checks.check_points`).
    """
    source = Path(path)
    label = f"scan {source}"
    matrix = None
    if isinstance(base_transform, str | os.PathLike):
        matrix = read_matrix(os.fspath(base_transform))
    elif base_transform is not None:
        matrix = np.asarray(base_transform, dtype=float)
    base_T_sensor = base_T_sensor_from(base_height, matrix)
    columns, num_non_finite = _read_columns(source, label)
    points = drop_no_returns(columns, label, num_non_finite, stacklevel=3)
    points[:, 3] = np.nan_to_num(points[:, 3], nan=0.0, posinf=0.0, neginf=0.0)
    points_base = to_base_frame(points, base_T_sensor)
    check_points(points_base, label, warn=False)
    return points_base


def _read_columns(source: Path, label: str) -> tuple[np.ndarray, int]:
    """``(N, 4)`` float32 x, y, z, intensity of a scan file, as stored, and the rows its reader
    already dropped for a non-finite value."""
    if not source.is_file():
        raise DataError(f"{label} does not exist (or is not a file)")
    suffix = source.suffix.lower()
    if suffix == ".pcd":
        from egonemo.data.pcd import read_pcd

        cloud = read_pcd(source)
        return cloud.points, cloud.num_dropped
    if suffix == ".npy":
        try:
            raw = np.load(source, allow_pickle=False)
        except (ValueError, OSError) as err:
            raise DataError(f"{label} is not a readable .npy array ({err})") from err
        check_shape(raw.shape, raw.dtype.kind, label, wide=True)
        columns = raw[:, :4].astype(np.float32)
        if columns.shape[1] == 3:
            columns = np.column_stack([columns, np.zeros(len(columns), np.float32)])
        return columns, 0
    if suffix == ".bin":
        return read_kitti_bin(source, label), 0
    raise DataError(
        f"{label}: unknown format {suffix or '(no suffix)'}; expected one of "
        f"{', '.join(SCAN_SUFFIXES)}"
    )


def read_kitti_bin(source: Path, label: str) -> np.ndarray:
    """``(N, 4)`` float32 x, y, z, intensity of a KITTI ``.bin`` (read-only, over its bytes),
    refused with :class:`DataError` when its length or values say it is something else."""
    data = source.read_bytes()
    size = len(data)
    if size == 0:
        raise DataError(f"{label} holds no points (0 bytes)")
    if size % KITTI_POINT_BYTES:
        xyz_only = (
            f"; it would be {size // 12} points of 12 bytes (float32 x, y, z without "
            "intensity): save those as an (N, 3) .npy"
            if size % 12 == 0
            else ""
        )
        raise DataError(
            f"{label}: {size} bytes is not a whole number of KITTI points (float32 x, y, z, "
            f"intensity: {KITTI_POINT_BYTES} bytes each){xyz_only}"
        )
    values = np.frombuffer(data, dtype="<f4").reshape(-1, 4)
    junk = junk_fraction(values)
    if junk > MAX_JUNK_FRACTION:
        as_float64 = np.frombuffer(data, dtype="<f8")
        if junk_fraction(as_float64) <= MAX_JUNK_FRACTION:
            layouts = f"{size // 32} points of x, y, z, intensity at 32 bytes a point"
            if size % 24 == 0:
                layouts += f" (or {size // 24} of x, y, z at 24)"
            raise DataError(
                f"{label} looks like float64 values (8 bytes each), not KITTI's float32: read "
                f"as float32, {junk:.0%} of its values lie beyond {MAX_ABS_VALUE:g} or below "
                f"{MIN_ABS_VALUE:g} in magnitude, and its {size} bytes would fit {layouts}. "
                "Write float32 (points.astype(np.float32).tofile(path)) or save an .npy"
            )
        raise DataError(
            f"{label}: {junk:.0%} of its values lie beyond {MAX_ABS_VALUE:g} or below "
            f"{MIN_ABS_VALUE:g} in magnitude, which no LiDAR measures: the file is not "
            "little-endian float32 x, y, z, intensity (KITTI's .bin); save the points as an .npy"
        )
    finite = values[np.isfinite(values).all(axis=1)]
    sample = finite[:: sample_step(len(finite))]
    if len(sample) >= MIN_POINTS_FOR_STATISTICS and looks_like_xyz_only(sample):
        negative = float((sample[:, 3] < 0).mean())
        raise DataError(
            f"{label} looks like float32 x, y, z without intensity (12 bytes a point) read as "
            f"KITTI's x, y, z, intensity (16): its 'intensity' is negative for {negative:.0%} "
            "of the points and spreads like the coordinates, and its 'z' spreads like x and y. "
            f"Its {size} bytes would be {size // 12} points of x, y, z: save them as an (N, 3) "
            ".npy, or append an intensity column before .tofile"
        )
    return values


def junk_fraction(values: np.ndarray) -> float:
    """Share of the finite values of an array beyond :data:`MAX_ABS_VALUE` or (non-zero) below
    :data:`MIN_ABS_VALUE` in magnitude (0 for an array without a finite value)."""
    magnitude = np.abs(values[np.isfinite(values)])
    if magnitude.size == 0:
        return 0.0
    junk = (magnitude > MAX_ABS_VALUE) | ((magnitude > 0) & (magnitude < MIN_ABS_VALUE))
    return float(junk.mean())


def looks_like_xyz_only(values: np.ndarray) -> bool:
    """Whether finite rows ``(N, 4)`` of a ``.bin`` are x, y, z-only points read 4 at a time.

    Read that way, row k holds values 4k…4k+3 of the file, so column j holds coordinate
    (k + j) mod 3 of a point: each column is x, y and z in equal shares and has the quantiles
    (:data:`PROFILE_QUANTILES`) of all coordinates. Yes when the "z" and "intensity" columns
    both do (within :data:`XYZ_PROFILE_TOLERANCE` of the coordinates' range) and more than
    :data:`MIN_NEGATIVE_INTENSITY_FRACTION` of the "intensities" are negative.
    """
    coords = values[:, :3].astype(np.float64)
    pooled = np.quantile(coords, PROFILE_QUANTILES)
    scale = pooled[-1] - pooled[0]
    if not scale > 0 or (values[:, 3] < 0).mean() <= MIN_NEGATIVE_INTENSITY_FRACTION:
        return False
    for column in (2, 3):
        profile = np.quantile(values[:, column].astype(np.float64), PROFILE_QUANTILES)
        if np.abs(profile - pooled).max() > XYZ_PROFILE_TOLERANCE * scale:
            return False
    return True


def base_T_sensor_from(
    base_height_m: float | None = None, matrix: np.ndarray | None = None
) -> np.ndarray:
    """The ``(4, 4)`` pose of the sensor in the base frame, from one of the two ways to give it.

    ``matrix``: the pose itself (rigid, last row 0 0 0 1). ``base_height_m``: a level sensor,
    x forward, whose origin is that high above the floor: it is moved so that the floor lies
    :data:`NOMINAL_BASE_HEIGHT_M` below the base origin. Neither: the identity (the scan is
    already in the base frame).
    """
    if base_height_m is not None and matrix is not None:
        raise DataError("give the sensor's pose as a height or as a 4x4 matrix, not both")
    if matrix is not None:
        m = np.asarray(matrix, dtype=float)
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise DataError(f"base_T_sensor: expected a finite 4x4 matrix, got shape {m.shape}")
        r = m[:3, :3]
        if not np.allclose(m[3], [0, 0, 0, 1]) or not np.allclose(r @ r.T, np.eye(3), atol=1e-4):
            raise DataError(
                "base_T_sensor: expected a rigid transform (an orthonormal rotation, last row "
                "0 0 0 1)"
            )
        return m
    out = np.eye(4)
    if base_height_m is not None:
        if not 0.0 < base_height_m < 10.0:
            raise DataError(f"base height {base_height_m} m: expected metres in (0, 10)")
        out[2, 3] = base_height_m - NOMINAL_BASE_HEIGHT_M
    return out


def read_matrix(text: str) -> np.ndarray:
    """A 4 × 4 matrix from a file (``.npy``, or 16 numbers as text) or 16 comma-separated
    numbers, row by row."""
    path = Path(text)
    if path.is_file():
        if path.suffix.lower() == ".npy":
            return np.asarray(np.load(path, allow_pickle=False), dtype=float)
        try:
            values = np.loadtxt(path, dtype=float, delimiter=None, ndmin=1).ravel()
        except ValueError as err:
            raise DataError(f"{path}: expected 16 numbers of a 4x4 matrix ({err})") from err
    else:
        try:
            values = np.array([float(v) for v in text.replace(",", " ").split()])
        except ValueError as err:
            raise DataError(
                f"base transform {text!r}: neither a file nor 16 numbers of a 4x4 matrix"
            ) from err
    if values.size != 16:
        raise DataError(f"base transform: expected 16 numbers (a 4x4 matrix), got {values.size}")
    return values.reshape(4, 4)


def to_base_frame(points: np.ndarray, base_T_sensor: np.ndarray) -> np.ndarray:
    """``(N, 4)`` points of the sensor's frame in the base frame (intensity kept)."""
    if np.array_equal(base_T_sensor, np.eye(4)):
        return points
    xyz = points[:, :3].astype(float) @ base_T_sensor[:3, :3].T + base_T_sensor[:3, 3]
    return np.column_stack([xyz, points[:, 3]]).astype(np.float32)
