"""The visibility mask of one scan: which BEV cells the LiDAR could see.

Per azimuth bin around the sensor, the farthest return over all beams bounds what was seen;
a cell whose centre lies beyond that range in its bin is invisible. A bin without any return
(open sky, or beyond the sensor's range) sees nothing.
"""

from __future__ import annotations

import numpy as np

from egonemo.data.grid import BEV_CELL_M, cell_centres

TWO_PI = 2.0 * np.pi


def farthest_return(points_base: np.ndarray, num_bins: int) -> np.ndarray:
    """``(num_bins,)`` farthest horizontal range per azimuth bin (0 where a bin is empty)."""
    p = np.asarray(points_base, dtype=np.float64)
    rng = np.hypot(p[:, 0], p[:, 1])
    bins = _azimuth_bin(p[:, 0], p[:, 1], num_bins)
    far = np.zeros(num_bins)
    np.maximum.at(far, bins, rng)
    return far


def visibility_mask(points_base: np.ndarray, num_bins: int = 720) -> np.ndarray:
    """``(100, 100)`` bool on the BEV grid: True where a cell centre is within the farthest
    return of its azimuth bin. ``points_base`` is ``(N, 2+)`` in the scan's base frame (uncropped:
    returns beyond the crop still show that the crop is seen up to its edge)."""
    far = farthest_return(points_base, num_bins)
    centres = cell_centres(BEV_CELL_M)
    x, y = centres[..., 0], centres[..., 1]
    return np.asarray(np.hypot(x, y) <= far[_azimuth_bin(x, y, num_bins)])


def _azimuth_bin(x: np.ndarray, y: np.ndarray, num_bins: int) -> np.ndarray:
    azimuth = np.mod(np.arctan2(y, x), TWO_PI)
    return np.asarray(np.minimum((azimuth / TWO_PI * num_bins).astype(np.int64), num_bins - 1))
