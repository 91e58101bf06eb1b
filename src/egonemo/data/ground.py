"""The floor height of a sequence, and the height-filtered 2D occupancy image.

The floor is estimated per sequence in the base frame: the median bottom ``cz - h/2`` of the
annotated boxes gives a prior (people stand on the floor), refined to the densest height of
LiDAR returns within ``search_m`` of it (the floor is the largest horizontal surface near the
robot). Without boxes the densest height below the sensor is used.
"""

from __future__ import annotations

import numpy as np

from egonemo.data.grid import BEV_CELL_M, BEV_CELLS, cell_index, in_crop


def estimate_ground_z(
    points_base: list[np.ndarray],
    box_bottoms_z: np.ndarray,
    search_m: float = 0.3,
    bin_m: float = 0.02,
    max_range_m: float = 10.0,
) -> float:
    """Floor height (m, base frame) from scans ``[(N, 3+)]`` and box bottoms ``(B,)``."""
    zs = [p[np.hypot(p[:, 0], p[:, 1]) < max_range_m, 2] for p in points_base if len(p)]
    z = np.concatenate(zs).astype(np.float64) if zs else np.zeros(0)
    bottoms = np.asarray(box_bottoms_z, dtype=float)
    bottoms = bottoms[np.isfinite(bottoms)]
    prior = float(np.median(bottoms)) if len(bottoms) else None
    if prior is not None:
        z = z[np.abs(z - prior) <= search_m]
        if len(z) == 0:
            return prior
    else:
        z = z[z < -0.3]  # below the sensor rig
        if len(z) == 0:
            raise ValueError("cannot estimate the floor: no boxes and no returns below the sensor")
    edges = np.arange(z.min(), z.max() + 2 * bin_m, bin_m)
    counts, edges = np.histogram(z, bins=edges)
    peak = int(np.argmax(counts))
    near = z[(z >= edges[peak] - bin_m) & (z < edges[peak + 1] + bin_m)]
    return float(np.median(near))


def occupancy_image(
    points_base: np.ndarray, ground_z: float, min_height_m: float = 0.2, max_height_m: float = 2.0
) -> np.ndarray:
    """``(100, 100)`` bool BEV image: cells with a return between ``min_height_m`` and
    ``max_height_m`` above the floor (the ground and the ceiling removed), as BFF's input."""
    p = np.asarray(points_base)
    h = p[:, 2] - ground_z
    keep = (h > min_height_m) & (h < max_height_m) & in_crop(p)
    iy, ix = cell_index(p[keep], BEV_CELL_M)
    image = np.zeros((BEV_CELLS, BEV_CELLS), dtype=bool)
    image[iy, ix] = True
    return image
