"""The bird's-eye-view (BEV) grid every model tensor lives on, and bilinear reads from it.

Convention (base frame, metres): the crop is the square [-E/2, E/2)² centred on the sensor,
with E = ``extent_m``; cells are ``cell_m`` wide. Maps are stored ``[..., iy, ix]`` (rows are
y, columns are x), both increasing with the coordinate:

    x = -E/2 + (ix + 0.5) · cell_m,     y = -E/2 + (iy + 0.5) · cell_m.

So ``imshow(map, origin="lower", extent=(-E/2, E/2, -E/2, E/2))`` shows +x (forward) to the
right and +y (left of the robot) up. A point belongs to cell ``floor((x + E/2) / cell_m)``
(half-open: x = +E/2 is outside).

Bilinear reads use the cell centres as sample points and clamp to the border (the same
numbers as ``grid_sample(align_corners=False, padding_mode="border")`` on
:meth:`BEVGrid.xy_to_normalized`); they are written as a 4-corner row lookup because
``grid_sample``'s CUDA backward is not deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor


@dataclass(frozen=True)
class BEVGrid:
    """The square BEV crop around the sensor and its cells."""

    extent_m: float = 20.0
    """Side of the square crop centred on the sensor, metres (the paper's 20 m × 20 m)."""
    cell_m: float = 0.2
    """Side of one BEV cell (= one pillar), metres (the paper's 0.2 m)."""

    def __post_init__(self) -> None:
        finite = math.isfinite(self.extent_m) and math.isfinite(self.cell_m)
        positive = finite and self.extent_m > 0 and self.cell_m > 0
        cells = self.extent_m / self.cell_m if positive else 0.0
        if not positive or abs(cells - round(cells)) > 1e-6 or cells < 2:
            raise ValueError(
                f"BEV grid: extent_m={self.extent_m} must be a multiple (at least 2) of "
                f"cell_m={self.cell_m}"
            )

    @property
    def num_cells(self) -> int:
        """Cells per side (100 for 20 m at 0.2 m)."""
        return round(self.extent_m / self.cell_m)

    @property
    def half_extent_m(self) -> float:
        """Half the crop side: the crop is [-half, half)² in x and y."""
        return 0.5 * self.extent_m

    def cell_centres(self, device: torch.device | None = None) -> Tensor:
        """(n,) float32 centre coordinate of each row/column, the same for x and y."""
        i = torch.arange(self.num_cells, dtype=torch.float32, device=device)
        return -self.half_extent_m + (i + 0.5) * self.cell_m

    def centres_xy(self, device: torch.device | None = None) -> Tensor:
        """(n, n, 2) the (x, y) of every cell, indexed ``[iy, ix]``."""
        c = self.cell_centres(device)
        yy, xx = torch.meshgrid(c, c, indexing="ij")
        return torch.stack([xx, yy], dim=-1)

    def cell_index(self, xy: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Cell indices ``ix, iy`` (long) and an ``inside`` mask for positions ``(..., 2)``."""
        ij = torch.floor((xy + self.half_extent_m) / self.cell_m).long()  # (..., 2)
        inside = ((ij >= 0) & (ij < self.num_cells)).all(dim=-1)
        return ij[..., 0], ij[..., 1], inside

    def contains(self, xy: Tensor) -> Tensor:
        """(...,) bool: positions ``(..., 2)`` inside the half-open crop."""
        h = self.half_extent_m
        return ((xy >= -h) & (xy < h)).all(dim=-1)

    def xy_to_normalized(self, xy: Tensor) -> Tensor:
        """Positions ``(..., 2)`` to ``grid_sample`` coordinates (``align_corners=False``).

        The crop edges map to ±1 and the last axis stays (x, y), i.e. (width, height) as
        ``grid_sample`` expects for a map indexed ``[iy, ix]``.
        """
        return xy / self.half_extent_m


#: How a bilinear read treats positions outside the crop: ``border`` reads the clamped border
#: value (the default), ``zeros`` takes features beyond the grid as 0 (``grid_sample``'s zero
#: padding; how the paper keeps querying outside the crop).
Padding = Literal["border", "zeros"]


def bilinear_sample(bev: Tensor, xy: Tensor, grid: BEVGrid, padding: Padding = "border") -> Tensor:
    """Bilinear features of ``bev (B, C, H, W)`` at base-frame positions ``xy (B, M, 2)``.

    Returns ``(B, M, C)``. Positions outside the crop read the clamped border value, or with
    ``padding="zeros"`` a blend towards 0 that reaches it one cell beyond the outer centres.
    """
    b, c, h, w = bev.shape
    n = grid.num_cells
    if (h, w) != (n, n):
        raise ValueError(f"BEV map is {h}x{w}; the grid has {n}x{n} cells")
    if xy.ndim != 3 or xy.shape[0] != b or xy.shape[2] != 2:
        raise ValueError(f"xy must be (B={b}, M, 2), got {tuple(xy.shape)}")
    if padding not in ("border", "zeros"):
        raise ValueError(f"padding must be border or zeros, not {padding!r}")
    # Continuous pixel coordinates: cell centre i sits at i (hence the -0.5).
    pix = (xy.to(bev.dtype) + grid.half_extent_m) / grid.cell_m - 0.5  # (B, M, 2)
    if padding == "border":
        pix = pix.clamp(0.0, n - 1.0)
        lo = pix.floor().clamp(max=n - 2).long()  # (B, M, 2); the last cell uses frac = 1
    else:
        pix = pix.clamp(-2.0, n + 1.0)  # far positions: every corner outside, as at -2
        lo = pix.floor().long()
    frac = pix - lo  # (B, M, 2) in [0, 1]
    x0, y0 = lo[..., 0], lo[..., 1]  # (B, M)
    x1, y1 = x0 + 1, y0 + 1
    fx, fy = frac[..., 0:1], frac[..., 1:2]  # (B, M, 1)
    # Rows of a (B·H·W, C) table: index_select copies whole feature rows (fast) and its
    # backward, index_add, is deterministic. One select for the four corners: its backward
    # is one index_add into one zero table, not four (each a (B·H·W, C) fill and sum).
    table = bev.permute(0, 2, 3, 1).reshape(b * h * w, c)  # (B·H·W, C)
    base = (torch.arange(b, device=bev.device) * (h * w))[:, None]  # (B, 1)
    iy = torch.stack([y0, y0, y1, y1])  # (4, B, M): corners 00, 01, 10, 11
    ix = torch.stack([x0, x1, x0, x1])
    rows = base + iy.clamp(0, n - 1) * w + ix.clamp(0, n - 1)  # (4, B, M)
    feats = table.index_select(0, rows.reshape(-1)).view(4, b, -1, c)
    if padding == "zeros":  # a corner beyond the grid reads 0
        inside = (ix >= 0) & (ix < n) & (iy >= 0) & (iy < n)
        feats = feats * inside[..., None].to(feats.dtype)
    top = feats[0] * (1 - fx) + feats[1] * fx
    bottom = feats[2] * (1 - fx) + feats[3] * fx
    return top * (1 - fy) + bottom * fy


def receptive_field(layers: list[tuple[int, int]]) -> int:
    """Receptive field, in input cells, of a chain of ``(kernel, stride)`` convolutions."""
    rf, jump = 1, 1
    for kernel, stride in layers:
        rf += (kernel - 1) * jump
        jump *= stride
    return rf
