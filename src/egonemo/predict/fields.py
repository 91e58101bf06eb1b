"""A small grid-backed MoDField: one mixture per square cell, nearest-cell lookup.

For hand-made maps in tests, benchmarks and plots (a uniform flow, a corridor, a junction);
the maps users predict on are EgoNeMo's estimate, a CLiFF-map CSV (``egonemo.load_cliff_map``)
or a NeMo-map model. Positions outside the grid are answered with the nearest border cell, and
:meth:`GridField.contains` says they are outside, so the predictor can fall back.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from egonemo.field import mixture_log_prob
from egonemo.mixture import SWGMM, check_query_shapes


def _as_xy(xy: npt.ArrayLike | Tensor, like: Tensor) -> Tensor:
    t = xy if isinstance(xy, Tensor) else torch.as_tensor(np.asarray(xy, dtype=float))
    if t.ndim != 2 or t.shape[1] != 2:
        raise ValueError(f"positions must be (M, 2), got shape {tuple(t.shape)}")
    return t.to(device=like.device, dtype=like.dtype)


class GridField:
    """A MoDField of ``(ny, nx)`` mixtures on square cells of ``cell_size_m``.

    Args:
        mixture: SWGMM with batch shape ``(ny, nx)``; row ``i`` is ``y``, column ``j`` is ``x``.
        origin_xy: the lower-left corner of cell (0, 0), metres.
        cell_size_m: the side of a cell, metres.
    """

    def __init__(self, mixture: SWGMM, origin_xy: tuple[float, float], cell_size_m: float) -> None:
        if len(mixture.batch_shape) != 2:
            raise ValueError(f"mixture must have batch shape (ny, nx), got {mixture.batch_shape}")
        if not cell_size_m > 0:
            raise ValueError(f"cell_size_m must be > 0, got {cell_size_m}")
        self.ny, self.nx = (int(n) for n in mixture.batch_shape)
        self.origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        self.cell_size_m = float(cell_size_m)
        self._flat = mixture.reshape(self.ny * self.nx)
        self._origin = torch.tensor(self.origin_xy, dtype=mixture.dtype, device=mixture.device)

    @classmethod
    def uniform(
        cls, mixture: SWGMM, half_extent_m: float = 10.0, centre_xy: tuple[float, float] = (0, 0)
    ) -> GridField:
        """The same mixture (batch shape ``()``) everywhere in a square of ``2·half_extent_m``."""
        one = mixture.reshape(1, 1)
        origin = (centre_xy[0] - half_extent_m, centre_xy[1] - half_extent_m)
        return cls(one, origin, 2.0 * half_extent_m)

    @classmethod
    def from_function(
        cls,
        fn: Callable[[np.ndarray], SWGMM],
        origin_xy: tuple[float, float],
        cell_size_m: float,
        shape: tuple[int, int],
    ) -> GridField:
        """Sample ``fn`` (cell centres ``(M, 2)`` → SWGMM ``(M,)``) at every cell of ``shape``."""
        ny, nx = shape
        centres = _centres(origin_xy, cell_size_m, ny, nx).reshape(-1, 2)
        return cls(fn(centres).reshape(ny, nx), origin_xy, cell_size_m)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the grid, metres."""
        x0, y0 = self.origin_xy
        return (x0, y0, x0 + self.nx * self.cell_size_m, y0 + self.ny * self.cell_size_m)

    def cell_centres(self) -> np.ndarray:
        """``(ny, nx, 2)`` centres of the cells."""
        return _centres(self.origin_xy, self.cell_size_m, self.ny, self.nx)

    def query(self, xy: npt.ArrayLike | Tensor) -> SWGMM:
        """Mixtures at positions ``(M, 2)`` (nearest cell; clamped to the grid), batch ``(M,)``."""
        pos = _as_xy(xy, self._origin)
        ij = torch.floor((pos - self._origin) / self.cell_size_m).long()
        col = ij[:, 0].clamp(0, self.nx - 1)
        row = ij[:, 1].clamp(0, self.ny - 1)
        return self._flat[row * self.nx + col]

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        """Log density ``(M,)`` of velocities (m/s, rad) at positions ``(M, 2)``."""
        check_query_shapes(xy, speed, heading)
        return mixture_log_prob(self.query(xy), speed, heading, heading_std_rad)

    def contains(self, xy: npt.ArrayLike | Tensor) -> np.ndarray:
        """``(M,)`` bool: inside the grid's extent."""
        pos = np.asarray(xy.detach().cpu() if isinstance(xy, Tensor) else xy, dtype=float)
        x0, y0, x1, y1 = self.bounds
        x, y = pos[:, 0], pos[:, 1]
        return np.asarray((x >= x0) & (x < x1) & (y >= y0) & (y < y1))


def _centres(origin_xy: tuple[float, float], cell_m: float, ny: int, nx: int) -> np.ndarray:
    xs = origin_xy[0] + (np.arange(nx) + 0.5) * cell_m
    ys = origin_xy[1] + (np.arange(ny) + 0.5) * cell_m
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], -1)
