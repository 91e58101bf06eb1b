"""A scan as a user has it: one file from their robot, in their sensor's frame.

Three formats: PCD (``.pcd``, any of ascii/binary/binary_compressed, through
:func:`egonemo.data.pcd.read_pcd`), NumPy (``.npy``, ``(N, 3)`` or ``(N, ≥4)`` x, y, z[,
intensity], any float dtype) and KITTI's raw ``.bin`` (float32 x, y, z, intensity, 16 bytes a
point). The model reads points in the *base frame* of JRDB's robot: x forward, y left, z up, the
floor about :data:`NOMINAL_BASE_HEIGHT_M` below the origin. :func:`to_base_frame` takes a user's
cloud there with either a 4 × 4 ``base_T_sensor`` or, for a level sensor, its height above the
floor. Non-finite points are dropped; a cloud with no finite point, or none in the crop, is
refused with an error naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egonemo.errors import DataError

NOMINAL_BASE_HEIGHT_M = 0.74
"""Height of the base origin above the floor on JRDB's robot (the simulator draws 0.72–0.76 m):
where a model trained on JRDB-like data expects the floor (at z ≈ −0.74 m)."""

SCAN_SUFFIXES = (".pcd", ".npy", ".bin")


def read_scan(path: str | Path) -> np.ndarray:
    """``(N, 4)`` float32 x, y, z, intensity of a ``.pcd``, ``.npy`` or KITTI ``.bin`` file,
    finite points only (intensity 0 where the file has none)."""
    source = Path(path)
    if not source.is_file():
        raise DataError(f"scan {source} does not exist (or is not a file)")
    suffix = source.suffix.lower()
    if suffix == ".pcd":
        from egonemo.data.pcd import read_pcd

        points: np.ndarray = read_pcd(source).points
        return points
    if suffix == ".npy":
        try:
            raw = np.load(source, allow_pickle=False)
        except (ValueError, OSError) as err:
            raise DataError(f"scan {source} is not a readable .npy array ({err})") from err
        if raw.ndim != 2 or raw.shape[1] < 3 or raw.dtype.kind not in "fiu":
            raise DataError(
                f"scan {source}: expected an (N, 3) or (N, >=4) numeric array of x, y, z[, "
                f"intensity], got shape {raw.shape} dtype {raw.dtype}"
            )
        cols = raw[:, :4].astype(np.float32)
        if cols.shape[1] == 3:
            cols = np.column_stack([cols, np.zeros(len(cols), np.float32)])
    elif suffix == ".bin":
        data = source.read_bytes()
        if len(data) % 16:
            raise DataError(
                f"scan {source}: {len(data)} bytes is not a whole number of KITTI points "
                "(float32 x, y, z, intensity: 16 bytes each)"
            )
        cols = np.frombuffer(data, dtype="<f4").reshape(-1, 4).copy()
    else:
        raise DataError(
            f"scan {source}: unknown format {suffix or '(no suffix)'}; expected one of "
            f"{', '.join(SCAN_SUFFIXES)}"
        )
    finite: np.ndarray = cols[np.isfinite(cols[:, :3]).all(axis=1)]
    if len(finite) == 0:
        raise DataError(f"scan {source} holds no finite point ({len(cols)} rows)")
    finite[:, 3] = np.nan_to_num(finite[:, 3], nan=0.0, posinf=0.0, neginf=0.0)
    return finite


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
