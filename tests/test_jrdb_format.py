"""JRDB calibration: the sign of the translation, pinned with the released values."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from egonemo.geometry import transform_points
from egonemo.jrdb_format import JRDB_CALIBRATION, frame_name, pointcloud_path


def test_upper_lidar_sits_above_the_base_and_turned_by_0_085_rad() -> None:
    base_T_upper = JRDB_CALIBRATION["upper_velodyne"].base_T_lidar()
    # The upper sensor's origin is 0.33529 m above the base origin (translation subtracted).
    np.testing.assert_allclose(transform_points(base_T_upper, [[0.0, 0.0, 0.0]]), [[0, 0, 0.33529]])
    # A point 5 m along the upper sensor's +x: rotated by +0.085 rad about z.
    expected = [5 * math.cos(0.085), 5 * math.sin(0.085), 0.33529]
    np.testing.assert_allclose(transform_points(base_T_upper, [[5.0, 0.0, 0.0]]), [expected])


def test_lower_lidar_sits_below_the_base() -> None:
    base_T_lower = JRDB_CALIBRATION["lower_velodyne"].base_T_lidar()
    np.testing.assert_allclose(
        transform_points(base_T_lower, [[1.0, 2.0, 0.0]]), [[1.0, 2.0, -0.13511]]
    )
    # The two sensors are 0.4704 m apart, not the 0.95 m a flipped sign would give.
    base_T_upper = JRDB_CALIBRATION["upper_velodyne"].base_T_lidar()
    assert base_T_upper[2, 3] - base_T_lower[2, 3] == 0.33529 + 0.13511


def test_paths() -> None:
    assert frame_name(7) == "000007.pcd"
    root = Path("/d/train_dataset")
    assert (
        pointcloud_path(root, "upper_velodyne", "s_0", 12)
        == root / "pointclouds/upper_velodyne/s_0/000012.pcd"
    )
