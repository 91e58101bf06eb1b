"""The JRDB on-disk layout and calibration, shared by the synthetic world and the readers.

Only names and constants live here, so that the writer (:mod:`egonemo.sim`) and the reader
(:mod:`egonemo.data`) cannot drift apart. Facts from the JRDB toolkit: each split root holds
``pointclouds/{upper,lower}_velodyne/<seq>/NNNNNN.pcd``, ``labels/labels_3d/<seq>.json``,
``timestamps/<seq>/frames_pc.json``, ``calibration/defaults.yaml`` and, for odometry,
``odometry/<seq>.json`` (the HST schema) or ``rosbags/<seq>.bag``.

Calibration (``defaults.yaml``, key ``calibrated``): a point in a LiDAR's frame is moved into
the base (label) frame by *subtracting* the listed translation and then rotating about z by
the listed yaw: ``p_base = R_z(yaw) (p_lidar - t)``. The translation is along z only, so the
order of the two steps does not matter; adding instead of subtracting puts the two sweeps
0.95 m apart, a known pitfall.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from egonemo.geometry import FloatArray, compose, pose_from_xy_yaw

#: Names of the split roots: the official ones first, then the renamed ones used by DR-SPAAM/HST.
TRAIN_ROOTS = ("train_dataset_with_activity", "train_dataset")
TEST_ROOTS = ("test_dataset_without_labels", "test_dataset")

LIDARS = ("upper_velodyne", "lower_velodyne")


class LidarCalibration(NamedTuple):
    """One LiDAR's entry of ``calibration/defaults.yaml`` (``lidar_<name>_to_rgb``)."""

    translation_m: tuple[float, float, float]
    """Subtracted from the LiDAR's points before the rotation."""
    rotation_rad: tuple[float, float, float]
    """Euler angles; JRDB uses only the last (yaw about z)."""

    def base_T_lidar(self) -> FloatArray:
        """The 4x4 pose of the LiDAR in the base frame: ``p_base = base_T_lidar @ p_lidar``."""
        t = np.asarray(self.translation_m, dtype=float)
        rotate = pose_from_xy_yaw(0.0, 0.0, self.rotation_rad[2])
        shift = pose_from_xy_yaw(-t[0], -t[1], 0.0, -t[2])
        return compose(rotate, shift)


#: The values of JRDB's released ``calibration/defaults.yaml``.
JRDB_CALIBRATION: dict[str, LidarCalibration] = {
    "upper_velodyne": LidarCalibration((0.0, 0.0, -0.33529), (0.0, 0.0, 0.085)),
    "lower_velodyne": LidarCalibration((0.0, 0.0, 0.13511), (0.0, 0.0, 0.0)),
}

#: Key of each LiDAR in ``defaults.yaml`` under ``calibrated``.
CALIBRATION_KEYS = {
    "upper_velodyne": "lidar_upper_to_rgb",
    "lower_velodyne": "lidar_lower_to_rgb",
}


#: Frame indices are below this (nine digits: ~2 years of frames at 15 Hz).
MAX_FRAME_INDEX = 10**9
_FRAME_KEY = re.compile(r"([0-9]{1,9})(\.[A-Za-z]+)?")


def frame_name(index: int, suffix: str = ".pcd") -> str:
    """``000123.pcd``: the zero-padded file and label key of a frame."""
    return f"{index:06d}{suffix}"


def frame_index(key: object) -> int | None:
    """The frame index of a key ``000123.pcd`` (or ``000123``, or the int 123); None if ``key``
    is not one (negative, more than nine digits, not decimal digits)."""
    if isinstance(key, bool):
        return None
    if isinstance(key, int):
        return key if 0 <= key < MAX_FRAME_INDEX else None
    if not isinstance(key, str):
        return None
    match = _FRAME_KEY.fullmatch(key)
    return int(match.group(1)) if match else None


def pointcloud_path(split_root: Path, lidar: str, sequence: str, index: int) -> Path:
    return split_root / "pointclouds" / lidar / sequence / frame_name(index)


def labels_3d_path(split_root: Path, sequence: str) -> Path:
    return split_root / "labels" / "labels_3d" / f"{sequence}.json"


def frames_pc_path(split_root: Path, sequence: str) -> Path:
    return split_root / "timestamps" / sequence / "frames_pc.json"


def calibration_path(split_root: Path) -> Path:
    return split_root / "calibration" / "defaults.yaml"


def odometry_path(split_root: Path, sequence: str) -> Path:
    return split_root / "odometry" / f"{sequence}.json"


def rosbag_path(split_root: Path, sequence: str) -> Path:
    return split_root / "rosbags" / f"{sequence}.bag"


def json_number(value: object) -> float | None:
    """A finite float from a JSON value (a number, or a string holding one); None otherwise
    (``NaN``, ``Infinity``, too large for a float, ``true``, objects, lists, null)."""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        return None
    try:
        number = float(value)
    except (ValueError, OverflowError):
        return None
    return number if math.isfinite(number) else None
