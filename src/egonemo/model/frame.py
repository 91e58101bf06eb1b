"""A local reference frame read off the scan's geometry, so the motion head predicts headings
relative to the structure around each position (a deviation from the paper).

Turning a scan turns every heading in it by the same angle. A network that predicts headings
in the base frame must learn that from random rotations alone, which on a CPU budget it does
not: the heading it learns stays uniform. Here a fixed, rotation-equivariant construction gives
every BEV cell a direction φ(x) from the occupancy image (points 0.3–2 m above the floor), and
the motion head predicts headings *relative* to φ, from features that need only be invariant:

- **Axis**: the orientation of the structure tensor J = G_σ * (∇o ∇oᵀ) of the occupancy o
  (Gaussian σ = ``axis_sigma_m``), turned by 90° so that it runs *along* walls, not across
  them. It is defined up to a half turn (an axis, not a direction).
- **Sign**: the axis is oriented so that the local mass of structure — the occupancy-weighted
  mean offset c(x) = Σ w (y − x) o(y) / Σ w o(y) with Gaussian weights w (σ =
  ``moment_sigma_m``) — lies on its right. In a corridor, someone walking along φ has the
  nearer wall on their right on either half, so a keep-right (or keep-left) convention becomes
  one relative heading everywhere instead of two that swap sides.
- **Invariants** for the head beside the learnt features: the coherence of J, its strength,
  |c|, the local mass of structure and c's component along φ. Where the scan shows nothing
  nearby, the mass is ~0, φ falls back to the base frame's x axis, and the head learns to be
  broad there.

Each step is a fixed convolution (Sobel, separable Gaussians), so the frame costs a few
hundred thousand multiply-adds per scan and works on any robot's scan; it has no parameters.
Written here because no library builds an oriented structure-tensor frame on a torch BEV grid
(kornia has structure-tensor corner responses, not this).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor
from torch.nn import functional as F

#: Channels of :func:`local_frame`: the unit vector (cos φ, sin φ), then the invariants.
FRAME_VECTOR_CHANNELS = 2
FRAME_INVARIANT_NAMES = ("coherence", "strength", "offset_m", "mass", "offset_along_m")
FRAME_CHANNELS = FRAME_VECTOR_CHANNELS + len(FRAME_INVARIANT_NAMES)

_EPS = 1e-6


def _gaussian(sigma_cells: float, device: torch.device) -> tuple[Tensor, Tensor]:
    """A normalised 1D Gaussian of radius ⌈3σ⌉ cells and its offsets in cells."""
    radius = max(math.ceil(3 * sigma_cells), 1)
    u = torch.arange(-radius, radius + 1, dtype=torch.float32, device=device)
    g = torch.exp(-0.5 * (u / sigma_cells) ** 2)
    return g / g.sum(), u


def _separable(x: Tensor, kx: Tensor, ky: Tensor) -> Tensor:
    """``x (B, C, H, W)`` cross-correlated with ``ky ⊗ kx`` (kx along W = x, ky along H = y).

    Zero padding: cells outside the crop count as empty.
    """
    c = x.shape[1]
    rx, ry = kx.numel() // 2, ky.numel() // 2
    x = F.conv2d(x, kx.view(1, 1, 1, -1).expand(c, 1, 1, -1), padding=(0, rx), groups=c)
    return F.conv2d(x, ky.view(1, 1, -1, 1).expand(c, 1, -1, 1), padding=(ry, 0), groups=c)


def local_frame(
    occupancy: Tensor, cell_m: float, axis_sigma_m: float = 1.0, moment_sigma_m: float = 1.5
) -> Tensor:
    """The oriented local frame of occupancy images ``(B, 1, H, W)`` (indexed [iy, ix]).

    Returns ``(B, 7, H, W)``: channels 0–1 the unit vector (cos φ, sin φ) in the base frame,
    then :data:`FRAME_INVARIANT_NAMES`, which do not change when the scan turns.
    """
    if occupancy.ndim != 4 or occupancy.shape[1] != 1:
        raise ValueError(f"occupancy must be (B, 1, H, W), got {tuple(occupancy.shape)}")
    occ = occupancy.float()
    dev = occ.device
    # Sobel gradients per metre (x along W, y along H).
    smooth = torch.tensor([1.0, 2.0, 1.0], device=dev) / 4
    diff = torch.tensor([-1.0, 0.0, 1.0], device=dev) / (2 * cell_m)
    gx = _separable(occ, diff, smooth)
    gy = _separable(occ, smooth, diff)
    g_axis, _ = _gaussian(axis_sigma_m / cell_m, dev)
    jxx, jxy, jyy = _separable(torch.cat([gx * gx, gx * gy, gy * gy], 1), g_axis, g_axis).unbind(1)
    # The gradient axis as a doubled angle is (Jxx − Jyy, 2Jxy); walls run across it (+90°,
    # i.e. the doubled angle negated).
    dx, dy = jyy - jxx, -2 * jxy
    strength = torch.sqrt(dx * dx + dy * dy)  # (B, H, W)
    coherence = strength / (jxx + jyy + _EPS)
    half = 0.5 * torch.atan2(dy, dx)
    ax, ay = torch.cos(half), torch.sin(half)
    # The occupancy moment: Σ w(u) u o / Σ w o, u the offset in metres.
    g_m, u = _gaussian(moment_sigma_m / cell_m, dev)
    ug = g_m * u * cell_m
    mass = _separable(occ, g_m, g_m)[:, 0]
    cx = _separable(occ, ug, g_m)[:, 0] / (mass + _EPS)
    cy = _separable(occ, g_m, ug)[:, 0] / (mass + _EPS)
    # Orient the axis so that c lies on its right, where the right normal of a is (a_y, −a_x).
    flip = (cx * ay - cy * ax) < 0
    sign = torch.where(flip, -1.0, 1.0)
    ax, ay = ax * sign, ay * sign
    invariants = [
        coherence,
        torch.log1p(strength * cell_m**2),
        torch.sqrt(cx * cx + cy * cy),
        mass,
        cx * ax + cy * ay,
    ]
    return torch.stack([ax, ay, *invariants], dim=1)


def frame_angle(vector: Tensor) -> Tensor:
    """φ (rad) of frame vectors ``(..., 2)`` read from the map (bilinear reads shorten them)."""
    return torch.atan2(vector[..., 1], vector[..., 0])
