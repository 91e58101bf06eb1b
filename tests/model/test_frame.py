from __future__ import annotations

import math

import torch

from egonemo.mixture import SWGMM
from egonemo.model.bev import BEVGrid
from egonemo.model.frame import FRAME_CHANNELS, local_frame
from egonemo.model.heads import MotionHead

GRID = BEVGrid()
N = GRID.num_cells


def corridor(walls_iy: tuple[int, int] = (40, 60)) -> torch.Tensor:
    """Two walls along x (rows iy = 40 and 60: y = -1.9 m and +2.1 m)."""
    occ = torch.zeros(1, 1, N, N)
    for iy in walls_iy:
        occ[0, 0, iy, 10:90] = 1.0
    return occ


def test_corridor_frame_runs_along_the_walls_with_the_nearer_wall_on_the_right() -> None:
    frame = local_frame(corridor(), GRID.cell_m)
    assert frame.shape == (1, FRAME_CHANNELS, N, N)
    # Nearer the lower wall (iy 44, y = -1.1 m): walking +x has it on the right.
    assert torch.allclose(frame[0, :2, 44, 50], torch.tensor([1.0, 0.0]), atol=1e-4)
    # Nearer the upper wall (iy 56): walking -x has it on the right.
    assert torch.allclose(frame[0, :2, 56, 50], torch.tensor([-1.0, 0.0]), atol=1e-4)
    coherence = frame[0, 2]
    assert coherence[44, 50] > 0.99  # one orientation only
    # The mass's offset is the same on both halves, and lies on the right (negative along y
    # in the frame's normal): its component along the frame is 0 in a straight corridor.
    assert abs(float(frame[0, 6, 44, 50])) < 1e-4
    assert torch.isclose(frame[0, 4, 44, 50], frame[0, 4, 56, 50], atol=1e-4)


def test_frame_turns_with_the_scan_and_its_invariants_do_not() -> None:
    gen = torch.Generator().manual_seed(3)
    occ = (torch.rand(1, 1, N, N, generator=gen) < 0.05).float()
    # Turn by +90°: (x, y) → (-y, x), i.e. cell (iy, ix) → (ix, 99 - iy).
    iy, ix = torch.meshgrid(torch.arange(N), torch.arange(N), indexing="ij")
    turned = torch.zeros_like(occ)
    turned[0, 0, ix, N - 1 - iy] = occ[0, 0, iy, ix]
    a, b = local_frame(occ, GRID.cell_m), local_frame(turned, GRID.cell_m)
    a_at = a[0, :, iy, ix]  # (7, N, N) at the source cells
    b_at = b[0, :, ix, N - 1 - iy]  # the same cells after the turn
    inner = (slice(None), slice(15, 85), slice(15, 85))
    # The vector turns by 90°: (ax, ay) → (-ay, ax) (cells with a near tie may flip; rare).
    turned_vec = torch.stack([-a_at[1], a_at[0]])
    close = (b_at[:2] - turned_vec).norm(dim=0)[inner[1:]] < 1e-3
    assert close.float().mean() > 0.99
    assert torch.allclose(b_at[2:][inner], a_at[2:][inner], atol=1e-3)


def test_head_headings_are_relative_to_the_frame() -> None:
    # Zero learnt features and zero invariants: the head's output is its bias, with headings
    # (k + 0.5) · 2π / 3; a frame at φ = π/2 adds a quarter turn to each.
    head = MotionHead(GRID, 4 + FRAME_CHANNELS, hidden=(8,), heading="vector", frame=True)
    bev = torch.zeros(1, 4 + FRAME_CHANNELS, N, N)
    bev[0, 5] = 1.0  # (cos φ, sin φ) = (0, 1)
    mix = SWGMM.from_raw(head(bev, torch.zeros(1, 1, 2)), 3)
    bev[0, 5], bev[0, 4] = 0.0, 1.0  # φ = 0
    base = SWGMM.from_raw(head(bev, torch.zeros(1, 1, 2)), 3)
    turned = torch.remainder(base.mean_heading + math.pi / 2, 2 * math.pi)
    assert torch.allclose(mix.mean_heading, turned, atol=1e-5)
