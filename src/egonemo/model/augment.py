"""Random azimuth rotation of a training scan and its targets (the paper's augmentation).

The scan, the motion samples and the BEV target maps are rotated together about the
sensor's vertical axis by a yaw ψ: points and sample positions by R(ψ), headings by +ψ, and
each target map is resampled at the rotated cell centres (nearest cell, so the sets the losses
build, s > 0 and m = 0, are moved, not blurred). Cells whose source lies outside the original
crop (the corners, for angles that are not multiples of 90°) have no label: they are marked
in ``frequency_valid`` and the frequency losses leave them out.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from egonemo.mixture import wrap_heading
from egonemo.model.batch import ScanSample
from egonemo.model.bev import BEVGrid


def random_yaw(generator: torch.Generator) -> float:
    """A yaw drawn uniformly from [0, 2π)."""
    return float(torch.rand((), generator=generator, dtype=torch.float64)) * 2 * math.pi


def _rotate_xy(xy: Tensor, yaw_rad: float) -> Tensor:
    """Rotate positions ``(..., 2)`` counter-clockwise by ``yaw_rad``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x, y = xy[..., 0], xy[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)


def rotate_sample(sample: ScanSample, yaw_rad: float, grid: BEVGrid) -> ScanSample:
    """``sample`` seen by a sensor turned by −``yaw_rad`` (everything rotates by +yaw)."""
    points = sample.points.clone()
    points[:, :2] = _rotate_xy(sample.points[:, :2], yaw_rad)
    motion = sample.motion.clone()
    motion[:, :2] = _rotate_xy(sample.motion[:, :2], yaw_rad)
    motion[:, 3] = wrap_heading(sample.motion[:, 3] + yaw_rad)
    # Each new cell reads the old map where it came from: R(−ψ) · centre.
    source = _rotate_xy(grid.centres_xy(device=sample.points.device).double(), -yaw_rad)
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
        points=points,
        motion=motion,
        frequency_score=resample(sample.frequency_score, 0.0),
        visible=resample(sample.visible, False),
        occupancy=resample(sample.occupancy, 0.0),
        frequency_valid=valid if sample.frequency_score is not None else None,
    )
