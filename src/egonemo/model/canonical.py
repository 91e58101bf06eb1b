"""A canonical frame for each scan: its walls turned diagonal to the pillar grid.

A deviation from the paper, off by default (``model.canonical: none``). The network reads a
scan through an axis-aligned pillar grid, so it is not equivariant to turns about the sensor:
its maps of one scan under different turns differ (docs/model.md, "Test-time rotations"), and
turns in which the walls cross the grid diagonally read best (the packaged model, on held-out
families: 1.53–1.55 nat per moving sample with walls at 45° to the grid, 1.55–1.59 with walls
along it, 1.57 for the scan as recorded). ``canonical: diagonal-walls`` therefore turns every
scan, in training and at inference, so that its dominant wall direction lies at 45° to the
grid, and turns the map back. A model trained so sees walls in one orientation (up to a
quarter turn) instead of all of them, which is less to learn and reads more consistently.

The dominant wall direction is the quadrupled-angle mean of the gradients of the occupancy
image (the structure tensor's orientation, for a four-fold pattern of walls): with θ the
direction of the Sobel gradient at each cell and w its squared magnitude,

    φ = ¼ atan2(Σ w sin 4θ, Σ w cos 4θ)                   (defined modulo 90°)

of the same height band as the occupancy input (0.3–2 m above the scan's floor). A turned scan
turns φ with it (modulo 90°, within about 4° on rooms turned by hand: the binary 0.2 m image
aliases oblique walls; tested), so the canonical frame is the same for every turn of a scan
up to a quarter turn. Training adds a random
quarter turn on top, so the network sees each scan in the four canonical orientations; at
inference ``rotations=4`` reads all four (``MoDEstimator(..., rotations=R)`` turns by
2πk/R from the canonical frame). Written by hand: no library computes a grid-free dominant
orientation of a point cloud's walls in a few lines of torch.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from egonemo.model.bev import BEVGrid
from egonemo.model.occupancy import occupancy_image

BAND_ABOVE_FLOOR_M = (0.3, 2.0)
"""The height band whose points are walls (the occupancy input's default band). Fixed, not a
setting: training and inference must find the same frame."""
FLOOR_QUANTILE = 0.1
"""The floor estimate's quantile (:func:`~egonemo.model.occupancy.estimate_floor_z`)."""
_SOBEL_X = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]])


def wall_angle(points: Tensor, grid: BEVGrid) -> float:
    """The dominant wall direction of a cloud ``(N, ≥3)`` in the base frame, radians in
    [−π/4, π/4) (directions are modulo a quarter turn); 0 for a cloud with no wall in the band."""
    image = occupancy_image([points], grid, BAND_ABOVE_FLOOR_M, FLOOR_QUANTILE).cpu()
    sobel = _SOBEL_X[None, None]
    gx = F.conv2d(image, sobel, padding=1)
    gy = F.conv2d(image, sobel.transpose(-1, -2), padding=1)
    theta = torch.atan2(gy, gx)
    weight = gx.square() + gy.square()
    s = float((weight * torch.sin(4 * theta)).sum())
    c = float((weight * torch.cos(4 * theta)).sum())
    if s == 0.0 and c == 0.0:
        return 0.0
    angle = math.atan2(s, c) / 4  # (−π/4, π/4]
    return angle - math.pi / 2 if angle >= math.pi / 4 else angle


def canonical_turn(points: Tensor, grid: BEVGrid) -> float:
    """The turn (radians, counter-clockwise) that brings the cloud's walls to 45° to the grid."""
    return math.pi / 4 - wall_angle(points, grid)
