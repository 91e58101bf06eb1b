"""Smoke training: the network learns a position-dependent flow from one synthetic scan.

A 4 m wide corridor along x (walls at y = ±2, a floor 0.7 m below the sensor); people walk
east in the left lane (y > 0) and west in the right one. No position-agnostic mixture can
beat the true lane mixture 0.5·east + 0.5·west; a model that reads the BEV features at each
position can, by up to ln 2. 50 AdamW steps take about 1 s on one idle CPU core (no wall-time
assertion here: the test machines are shared).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import torch

from egonemo.mixture import SWGMM
from egonemo.model.batch import ScanSample, collate
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig

EAST = (1.3, 0.0)  # (speed m/s, heading rad) of the left lane
WEST = (1.0, math.pi)
STD = (0.1, 0.15)


def corridor_points(gen: torch.Generator) -> torch.Tensor:
    """(N, 4) walls at y = ±2 and a floor, in the base frame."""
    n = 3000
    x = torch.rand(n, generator=gen) * 20 - 10
    z = torch.rand(n, generator=gen) * 2.2 - 0.7
    side = torch.where(torch.rand(n, generator=gen) < 0.5, -2.0, 2.0)
    intensity = torch.rand(n, generator=gen)
    walls = torch.stack([x, side + 0.03 * torch.randn(n, generator=gen), z, intensity], 1)
    fx = torch.rand(n, generator=gen) * 20 - 10
    fy = torch.rand(n, generator=gen) * 4 - 2
    floor = torch.stack([fx, fy, torch.full((n,), -0.7), 0.2 * torch.rand(n, generator=gen)], 1)
    return torch.cat([walls, floor])


def lane_samples(gen: torch.Generator, n: int) -> torch.Tensor:
    """(2n, 4) motion samples x, y, speed, heading: n per lane."""
    out = []
    for lane, (speed, heading) in ((1.0, EAST), (-1.0, WEST)):
        x = torch.rand(n, generator=gen) * 16 - 8
        y = lane * (0.3 + torch.rand(n, generator=gen) * 1.4)
        s = speed + STD[0] * torch.randn(n, generator=gen)
        a = torch.remainder(heading + STD[1] * torch.randn(n, generator=gen), 2 * math.pi)
        out.append(torch.stack([x, y, s, a], 1))
    return torch.cat(out)


def test_smoke_overfit_beats_the_position_agnostic_reference(
    make_config: Callable[..., EgoNeMoConfig],
) -> None:
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    cfg = make_config("motion")
    model = EgoNeMo(cfg.model)
    points = corridor_points(gen)
    train = collate([ScanSample(points, lane_samples(gen, 200))])
    test = collate([ScanSample(points, lane_samples(gen, 200))])
    optim = torch.optim.AdamW(model.parameters(), lr=1e-2, weight_decay=cfg.optim.weight_decay)
    loss_cfg = dataclasses.replace(cfg.loss, grid_sampling=False)
    for _ in range(50):
        optim.zero_grad()
        losses = model.training_losses(train, loss_cfg, gen)
        losses.total.backward()  # type: ignore[no-untyped-call]
        optim.step()
    # Held-out samples of the same scan, scored with the batch statistics of that scan: after
    # 50 fast steps BatchNorm's running averages still lag the weights (PointPillars' pitfall
    # with short runs), and what is tested here is that the heads learned, not BN's averages.
    with torch.no_grad():
        nll = model.compute_losses(model(test), test, loss_cfg).motion.item()
    lanes = SWGMM(
        weights=[0.5, 0.5],
        mean_speed=[EAST[0], WEST[0]],
        mean_heading=[EAST[1], WEST[1]],
        cov=[[[STD[0] ** 2, 0.0], [0.0, STD[1] ** 2]]] * 2,
    )
    reference = -lanes.log_prob(
        test.motion_speed_mps[0].double(), test.motion_heading_rad[0].double()
    )
    assert nll < reference.mean().item() - 0.1, (nll, reference.mean().item())
