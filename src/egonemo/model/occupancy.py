"""The occupancy-image input (the paper's BFF*): points → 2D occupancy → conv stem.

The paper builds BFF*'s input by removing the ground and ceiling points and projecting the
rest onto the BEV grid. :func:`occupancy_image` does that per scan with a floor height
estimated from the scan itself (the floor is ~0.7 m below the base origin but differs per
robot and sequence, so it is never assumed). :class:`OccupancyEncoder` maps the image to a
pseudo-image of the pillar encoder's shape, so the same backbone and heads follow.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from egonemo.model.backbone import conv_bn_relu
from egonemo.model.bev import BEVGrid


def estimate_floor_z(points: Tensor, quantile: float = 0.1) -> Tensor:
    """Floor height of one scan ``(N, ≥3)``: the median z of the points below the quantile.

    Returns a 0-d tensor; 0 for an empty cloud.
    """
    z = points[:, 2]
    if z.numel() == 0:
        return z.new_zeros(())
    # torch.quantile's linear interpolation lies in [z_(k), z_(k+1)] with k = ⌊q·(n − 1)⌋ and
    # only reaches z_(k+1) when it equals z_(k), so ``z <= quantile`` keeps exactly the points
    # ``z <= z_(k)``: the k-th order statistic is all it takes (a selection, not a sort).
    k = math.floor(quantile * (z.numel() - 1))
    low = z[z <= torch.kthvalue(z, k + 1).values]
    return low.median()


def occupancy_image(
    clouds: Sequence[Tensor],
    grid: BEVGrid,
    band_above_floor_m: tuple[float, float] = (0.3, 2.0),
    floor_quantile: float = 0.1,
) -> Tensor:
    """Binary occupancy ``(B, 1, H, W)`` float: 1 where a point lies in the height band.

    ``clouds``: B tensors ``(N_b, ≥3)`` in the base frame. The floor is estimated per scan from
    the points inside the crop.
    """
    n = grid.num_cells
    device = clouds[0].device if clouds else None
    image = torch.zeros(len(clouds), n * n, device=device)  # (B, H*W)
    for b, cloud in enumerate(clouds):
        pts = cloud.to(device=device, dtype=torch.float32)
        pts = pts[pts[:, :3].isfinite().all(1)]
        ix, iy, inside = grid.cell_index(pts[:, :2])
        pts, ix, iy = pts[inside], ix[inside], iy[inside]
        height = pts[:, 2] - estimate_floor_z(pts, floor_quantile)
        hit = (height >= band_above_floor_m[0]) & (height < band_above_floor_m[1])
        image[b, iy[hit] * n + ix[hit]] = 1.0
    return image.view(len(clouds), 1, n, n)


class OccupancyEncoder(nn.Module):
    """Occupancy ``(B, 1, H, W)`` → pseudo-image ``(B, C, H, W)`` by a 3×3 conv stem."""

    def __init__(self, stem_channels: Sequence[int] = (32, 64), bn_momentum: float = 0.01) -> None:
        super().__init__()
        layers, c = [], 1
        for width in stem_channels:
            layers.append(conv_bn_relu(c, width, momentum=bn_momentum))
            c = width
        self.stem = nn.Sequential(*layers)
        self.channels = c

    def forward(self, occupancy: Tensor) -> Tensor:
        if occupancy.ndim != 4 or occupancy.shape[1] != 1:
            raise ValueError(f"occupancy must be (B, 1, H, W), got {tuple(occupancy.shape)}")
        return self.stem(occupancy)  # type: ignore[no-any-return]
