"""Forward cost of the EgoNeMo network on this CPU: time, FLOPs by module, parameters.

    PYTHONPATH=src python benchmarks/bench_model.py [--points 60000] [--batch 1 8] [--repeats 5]

For each input kind of the paper's "Ours" preset (full-size defaults), one synthetic scan of
``--points`` points (floor, walls, clutter) is replicated to the batch size and pushed
through encoder → backbone → frequency head, plus the motion head at every BEV cell centre
(10⁴ queries per scan, the densest grid an export uses). FLOPs are counted with
``torch.utils.flop_counter.FlopCounterMode`` (matmuls and convolutions, 2 per multiply-add;
scatter, BatchNorm and elementwise work are not counted), then compared with the median
measured time as achieved GFLOP/s.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from collections.abc import Callable
from functools import partial

import torch
from torch.utils.flop_counter import FlopCounterMode

from egonemo.model.network import EgoNeMo
from egonemo.model.occupancy import occupancy_image
from egonemo.model.presets import preset

#: Top-level modules whose FLOPs are listed (FlopCounterMode names them by class).
MODULES = ("PillarEncoder", "OccupancyEncoder", "BEVBackbone", "MotionHead", "FrequencyHead")


def synthetic_scan(n: int, gen: torch.Generator) -> torch.Tensor:
    """(n, 4) points in a 40 m radius: half floor, a third walls, the rest clutter."""
    n_floor, n_wall = n // 2, n // 3
    n_clutter = n - n_floor - n_wall
    r = 40 * torch.rand(n_floor, generator=gen).sqrt()
    a = 2 * math.pi * torch.rand(n_floor, generator=gen)
    floor = torch.stack([r * a.cos(), r * a.sin(), torch.full_like(r, -0.72)], 1)
    t = torch.rand(n_wall, generator=gen) * 30 - 15
    side = torch.where(torch.rand(n_wall, generator=gen) < 0.5, -3.0, 4.0)
    walls = torch.stack([t, side, torch.rand(n_wall, generator=gen) * 3 - 0.7], 1)
    clutter = (torch.rand(n_clutter, 3, generator=gen) * 2 - 1) * torch.tensor([15, 15, 1.5])
    xyz = torch.cat([floor, walls, clutter])
    return torch.cat([xyz, torch.rand(n, 1, generator=gen)], 1)


def encoder_only(model: EgoNeMo, clouds: list[torch.Tensor]) -> None:
    """The stage before the backbone: pillars, or occupancy image + stem."""
    if model.pillars is not None:
        model.pillars(clouds)
    else:
        assert model.occupancy_encoder is not None
        occ = model.cfg.occupancy
        image = occupancy_image(clouds, model.grid, occ.band_above_floor_m, occ.floor_quantile)
        model.occupancy_encoder(image)


def timed(fn: Callable[[], None], repeats: int) -> list[float]:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def forward(model: EgoNeMo, clouds: list[torch.Tensor], xy: torch.Tensor) -> None:
    bev = model.encode(clouds)
    model.motion(bev, xy)
    model.frequency(bev)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=60_000)
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--input", nargs="+", default=["points", "occupancy"])
    args = parser.parse_args()
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    scan = synthetic_scan(args.points, gen)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs")
    for kind in args.input:
        model = EgoNeMo(preset("motion-gs-freq-pni", input=kind).model).eval()
        params = sum(p.numel() for p in model.parameters())
        print(f"\ninput={kind}: {params / 1e6:.2f} M parameters")
        grid_xy = model.grid.centres_xy().reshape(1, -1, 2)  # (1, 10⁴, 2)
        for b in args.batch:
            clouds = [scan] * b
            xy = grid_xy.expand(b, -1, -1)
            with torch.no_grad():
                counter = FlopCounterMode(display=False)
                with counter:
                    forward(model, clouds, xy)
                times = timed(partial(forward, model, clouds, xy), args.repeats)
                enc = timed(partial(encoder_only, model, clouds), args.repeats)
            med = statistics.median(times)
            total = counter.get_total_flops()
            by_module = counter.get_flop_counts()
            parts = []
            for name in MODULES:
                if name in by_module:
                    parts.append(f"{name} {sum(by_module[name].values()) / 1e9 / b:.2f}")
            print(
                f"  batch {b}: median {med * 1e3:7.1f} ms ({med * 1e3 / b:6.1f} ms/scan; "
                f"min {min(times) * 1e3:.1f}, max {max(times) * 1e3:.1f}) | "
                f"{total / 1e9:.2f} GFLOP ({total / 1e9 / b:.2f}/scan: {', '.join(parts)}) | "
                f"{total / med / 1e9:.1f} GFLOP/s | encoder stage median "
                f"{statistics.median(enc) * 1e3:.1f} ms (min {min(enc) * 1e3:.1f})"
            )


if __name__ == "__main__":
    main()
