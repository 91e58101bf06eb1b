"""The crop and the bird's-eye-view (BEV) grid every scan record and the model share.

Axes, written once here so that the model and the plots import them instead of re-deriving:

- The crop is the square ``|x| < 10 m, |y| < 10 m`` around the sensor, in the base frame of the
  scan (x forward, y left). A point exactly on the +10 m edge is outside (half-open cells).
- A map is a ``(H, W) = (100, 100)`` array indexed ``[iy, ix]``: row ``iy`` runs along +y,
  column ``ix`` along +x, and cell ``(iy, ix)`` has its centre at
  ``x = -10 + (ix + 0.5) * 0.2``, ``y = -10 + (iy + 0.5) * 0.2``.
  Row 0 is the most negative y, so ``imshow(map, origin="lower", extent=CROP_EXTENT)`` draws it
  with +x to the right and +y up.
- The frequency histogram is accumulated at 0.1 m in the world frame and pooled to this grid
  (see :mod:`egonemo.data.frequency`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

CROP_SIZE_M = 20.0
"""Side of the square crop around the sensor."""
CROP_HALF_M = CROP_SIZE_M / 2.0
BEV_CELL_M = 0.2
"""Side of one BEV cell (the PointPillars pillar size of the paper)."""
BEV_CELLS = round(CROP_SIZE_M / BEV_CELL_M)
"""Cells along each axis of a BEV map."""
FREQUENCY_CELL_M = 0.1
"""Side of the world-frame histogram cell of the frequency target (paper §3.2.1)."""
CROP_EXTENT = (-CROP_HALF_M, CROP_HALF_M, -CROP_HALF_M, CROP_HALF_M)
"""``(x_min, x_max, y_min, y_max)`` of the crop, for matplotlib's ``extent``."""

assert BEV_CELLS == 100, "20 m / 0.2 m must give 100 cells"
assert abs(BEV_CELLS * BEV_CELL_M - CROP_SIZE_M) < 1e-9


def in_crop(xy: npt.ArrayLike) -> np.ndarray:
    """``(N,)`` bool: which base-frame positions ``(N, 2+)`` lie inside the crop."""
    p = np.asarray(xy, dtype=float)
    return np.asarray(
        (p[:, 0] >= -CROP_HALF_M)
        & (p[:, 0] < CROP_HALF_M)
        & (p[:, 1] >= -CROP_HALF_M)
        & (p[:, 1] < CROP_HALF_M)
    )


def cell_index(
    xy: npt.ArrayLike, cell_m: float = BEV_CELL_M, half_m: float = CROP_HALF_M
) -> tuple[np.ndarray, np.ndarray]:
    """Integer cell indices ``(iy, ix)``, each ``(N,)``, of positions ``(N, 2+)``.

    Positions outside the crop give indices outside ``[0, cells)``; mask them with
    :func:`in_crop` first.
    """
    p = np.asarray(xy, dtype=float)
    ix = np.floor((p[:, 0] + half_m) / cell_m).astype(np.int64)
    iy = np.floor((p[:, 1] + half_m) / cell_m).astype(np.int64)
    return iy, ix


def cell_centres(cell_m: float = BEV_CELL_M, half_m: float = CROP_HALF_M) -> np.ndarray:
    """``(H, W, 2)`` base-frame ``(x, y)`` of every cell centre, indexed ``[iy, ix]``."""
    cells = round(2 * half_m / cell_m)
    c = -half_m + (np.arange(cells) + 0.5) * cell_m
    x, y = np.meshgrid(c, c, indexing="xy")  # x varies along columns, y along rows
    return np.stack([x, y], axis=-1)
