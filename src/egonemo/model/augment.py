"""Random azimuth rotation of a training scan and its targets (the paper's augmentation).

The one implementation, used by the training dataset (:mod:`egonemo.data.dataset`) and by
your own loop alike. The scan, the motion samples and the BEV target maps are rotated together
about the sensor's vertical axis by a yaw ψ: points and sample positions by R(ψ), headings by
+ψ (wrapped to [0, 2π)), and each map is resampled at the rotated cell centres (nearest cell, so
the sets the losses build, s > 0 and m = 0, are moved, not blurred). Points and samples that the
turn pushes out of the crop are dropped. Map cells whose source lies outside the original crop
(the corners, for angles that are not multiples of 90°) have no label: they read 0 / False and
are marked False in ``frequency_valid``, which the frequency losses leave out.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from egonemo.mixture import wrap_heading
from egonemo.model.batch import ScanSample
from egonemo.model.bev import BEVGrid


def random_yaw(generator: torch.Generator) -> float:
    """A yaw in radians drawn uniformly from [0, 2π) (one draw from ``generator``)."""
    return float(torch.rand((), generator=generator, dtype=torch.float64)) * 2 * math.pi


def rotate_xy(xy: Tensor, yaw_rad: float) -> Tensor:
    """Rotate positions ``(..., 2)`` counter-clockwise by ``yaw_rad``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x, y = xy[..., 0], xy[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)


def rotate_sample(sample: ScanSample, yaw_rad: float, grid: BEVGrid) -> ScanSample:
    """``sample`` seen by a sensor turned by −``yaw_rad`` (everything rotates by +yaw).

    Points ``(N, 3|4)`` and motion samples ``(M, 4)`` keep their order, less those outside
    ``grid``'s crop after the turn. Maps ``(..., H, W)`` of any dtype are resampled (nearest
    cell); ``frequency_valid`` ``(H, W)`` is set whenever the sample has a frequency score.
    """
    points = sample.points.clone()
    points[:, :2] = rotate_xy(sample.points[:, :2], yaw_rad)
    motion = sample.motion.clone()
    motion[:, :2] = rotate_xy(sample.motion[:, :2], yaw_rad)
    motion[:, 3] = wrap_heading(sample.motion[:, 3] + yaw_rad)
    # Each new cell reads the old map where it came from: R(−ψ) · centre.
    source = rotate_xy(grid.centres_xy(device=sample.points.device).double(), -yaw_rad)
    ix, iy, inside = grid.cell_index(source)  # (H, W) each
    n = grid.num_cells
    ix, iy = ix.clamp(0, n - 1), iy.clamp(0, n - 1)

    def resample(raster: Tensor | None, fill: float | bool) -> Tensor | None:
        if raster is None:
            return None
        moved = raster[..., iy, ix]  # (..., H, W)
        return torch.where(inside, moved, torch.full_like(moved, fill))

    valid = inside if sample.frequency_valid is None else resample(sample.frequency_valid, False)
    return ScanSample(
        points=points[grid.contains(points[:, :2])],
        motion=motion[grid.contains(motion[:, :2])],
        frequency_score=resample(sample.frequency_score, 0.0),
        visible=resample(sample.visible, False),
        occupancy=resample(sample.occupancy, 0.0),
        frequency_valid=valid if sample.frequency_score is not None else None,
    )
