"""Latency of trajectory prediction for one scene: 50 pedestrians, k = 3, horizon 12.

The map queries are included and cost what EgoNeMo's do: the stand-in field samples a
(64, 100, 100) BEV feature map bilinearly at the query positions, runs the motion head's MLP
(64 → 128 → 64 → 18, ReLU) and builds the mixture with ``SWGMM.from_raw`` (weights are random:
the cost does not depend on them). A cheap nearest-cell ``GridField`` is timed as well, and the
CLiFF-LHMP and constant-velocity baselines on the same scene. Reported: the median over many
runs, the floor (FLOPs per scene and what they cost at this machine's measured matmul rate),
and where the time goes (queries, reweighting, the rest).

    PYTHONPATH=src python benchmarks/bench_predict.py [--runs 300] [--threads 1]
"""

from __future__ import annotations

import argparse
import itertools
import math
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from egonemo.mixture import SWGMM
from egonemo.predict import GridField, HMPConfig, predict_trajectories
from egonemo.predict.baselines import cliff_lhmp, constant_velocity
from egonemo.predict.hmp import reweighted_modes

CHANNELS, GRID, CROP_HALF_M = 64, 100, 10.0
HIDDEN = (128, 64)
K_COMPONENTS = 3


class MLPField:
    """EgoNeMo's per-query work on random weights: bilinear BEV sampling, MLP, from_raw."""

    def __init__(self, seed: int = 0) -> None:
        gen = torch.Generator().manual_seed(seed)
        self.bev = torch.randn(1, CHANNELS, GRID, GRID, generator=gen)  # (1, C, H, W) float32
        sizes = (CHANNELS, *HIDDEN, 6 * K_COMPONENTS)
        layers: list[torch.nn.Module] = []
        for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
            layers.append(torch.nn.Linear(n_in, n_out))
            if i < len(sizes) - 2:
                layers.append(torch.nn.ReLU())
        torch.manual_seed(seed)
        self.mlp = torch.nn.Sequential(*layers).eval()

    def query(self, xy: Tensor) -> SWGMM:
        grid = (xy.to(torch.float32) / CROP_HALF_M).view(1, 1, -1, 2)  # x → width, y → height
        feat = F.grid_sample(self.bev, grid, mode="bilinear", align_corners=False)  # (1, C, 1, M)
        raw = self.mlp(feat[0, :, 0].T)  # (M, 18)
        return SWGMM.from_raw(raw, K_COMPONENTS)

    def log_prob(self, xy, speed, heading, heading_std_rad=None):  # type: ignore[no-untyped-def]
        return self.query(torch.as_tensor(xy)).log_prob(speed, heading, heading_std_rad).numpy()

    def contains(self, xy: Tensor) -> Tensor:
        return (xy.abs() < CROP_HALF_M).all(-1)


def grid_field(seed: int = 0) -> GridField:
    gen = torch.Generator().manual_seed(seed)
    raw = torch.randn(GRID, GRID, K_COMPONENTS, 6, generator=gen, dtype=torch.float64)
    return GridField(SWGMM.from_raw(raw), (-CROP_HALF_M, -CROP_HALF_M), 2 * CROP_HALF_M / GRID)


def scene(num_ped: int = 50, t_obs: int = 7, dt_s: float = 0.333, seed: int = 0) -> Tensor:
    """``(P, T_obs, 2)`` straight walkers at 0.6–1.6 m/s inside the central 12 m × 12 m."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-6, 6, (num_ped, 1, 2))
    heading = rng.uniform(0, 2 * math.pi, (num_ped, 1, 1))
    speed = rng.uniform(0.6, 1.6, (num_ped, 1, 1))
    n = np.arange(t_obs)[None, :, None]
    direction = np.concatenate([np.cos(heading), np.sin(heading)], -1)
    return torch.as_tensor(start + n * dt_s * speed * direction)


def median_ms(fn: Callable[[], object], runs: int, warmup: int = 20) -> float:
    """Median CPU time of this thread per call, ms.

    CPU time rather than wall time: on a machine whose cores are shared with other jobs, time
    spent descheduled is not the code's. (``--wall`` switches to wall-clock time.)
    """
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        start = CLOCK()
        fn()
        times.append(CLOCK() - start)
    return 1e3 * statistics.median(times)


CLOCK: Callable[[], float] = time.thread_time


def floor_flops(num_roll: int, horizon: int) -> float:
    """Multiply-adds ×2 of the map queries; the rollout's own arithmetic is ~100 flops per
    rollout and step, negligible next to them."""
    mlp = sum(a * b for a, b in zip((CHANNELS, *HIDDEN), (*HIDDEN, 6 * K_COMPONENTS), strict=True))
    bilinear = 4 * CHANNELS
    return 2.0 * num_roll * horizon * (mlp + bilinear)


def count_ops(fn: Callable[[], object]) -> int:
    """Top-level aten ops one call runs."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        fn()
    return sum(e.count for e in prof.key_averages() if e.key.startswith("aten::"))


def egonemo_field(seed: int = 0) -> object:
    """EgoNeMo's own field: the paper-size "Ours" network (random weights) on a synthetic scan."""
    from egonemo.model.estimator import MoDEstimator
    from egonemo.model.network import EgoNeMo
    from egonemo.model.presets import preset

    torch.manual_seed(seed)
    cfg = preset("motion-gs-freq-pni")
    est = MoDEstimator.from_model(EgoNeMo(cfg.model), cfg, device="cpu")
    rng = np.random.default_rng(seed)
    points = np.column_stack(
        [rng.uniform(-10, 10, (20000, 2)), rng.uniform(-0.7, 2.0, 20000), np.ones(20000)]
    ).astype(np.float32)
    return est.estimate(points)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=300)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--pedestrians", type=int, default=50)
    parser.add_argument("--k", type=int, default=3)
    parser.add_argument("--horizon", type=int, default=12)
    parser.add_argument("--wall", action="store_true", help="time wall clock, not thread CPU")
    args = parser.parse_args()
    global CLOCK
    CLOCK = time.perf_counter if args.wall else time.thread_time
    torch.set_num_threads(args.threads)
    dt_s, horizon, k = 0.333, args.horizon, args.k
    obs = scene(args.pedestrians, dt_s=dt_s)
    mlp_field, cheap, lidar_field = MLPField(), grid_field(), egonemo_field()
    torch_cfg = HMPConfig(backend="torch")
    num_roll = args.pedestrians * k
    print(
        f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, "
        f"{torch.get_num_threads()} thread(s); P={args.pedestrians} k={k} H={horizon}; "
        f"median of {args.runs} runs, {'wall' if args.wall else 'thread CPU'} time"
    )

    with torch.inference_mode():
        rows = [
            (
                "EgoNeMo-HMP, EgoNeMo's LidarMoDField",
                lambda: predict_trajectories(lidar_field, obs, dt_s, horizon, k),  # type: ignore[arg-type]
            ),
            (
                "EgoNeMo-HMP, MLP stand-in field",
                lambda: predict_trajectories(mlp_field, obs, dt_s, horizon, k),
            ),
            ("EgoNeMo-HMP, GridField", lambda: predict_trajectories(cheap, obs, dt_s, horizon, k)),
            (
                "EgoNeMo-HMP, MLP field, torch backend",
                lambda: predict_trajectories(mlp_field, obs, dt_s, horizon, k, torch_cfg),
            ),
            (
                "EgoNeMo-HMP, GridField, torch backend",
                lambda: predict_trajectories(cheap, obs, dt_s, horizon, k, torch_cfg),
            ),
            (
                "CLiFF-LHMP (k rollouts), MLP field",
                lambda: cliff_lhmp(mlp_field, obs, dt_s, horizon, k),
            ),
            (
                "CLiFF-LHMP (20 rollouts), MLP field",
                lambda: cliff_lhmp(mlp_field, obs, dt_s, horizon, 20),
            ),
            ("constant velocity", lambda: constant_velocity(None, obs, dt_s, horizon, k)),
        ]
        for name, fn in rows:
            print(f"{name:40s} {median_ms(fn, args.runs):8.3f} ms")

        # Where the time goes: one step's pieces, for all P·k rollouts.
        pos = obs[:, -1].repeat_interleave(k, 0)
        grid = (pos.to(torch.float32) / CROP_HALF_M).view(1, 1, -1, 2)
        feat = F.grid_sample(mlp_field.bev, grid, mode="bilinear", align_corners=False)
        feat = feat[0, :, 0].T
        raw = mlp_field.mlp(feat)
        prior = mlp_field.query(pos)
        speed = torch.ones(num_roll, dtype=torch.float64)
        pieces = {
            "LidarMoDField query (SWGMM)": lambda: lidar_field.query(pos),  # type: ignore[attr-defined]
            "LidarMoDField query_arrays (fast path)": lambda: lidar_field.query_arrays(  # type: ignore[attr-defined]
                pos.numpy()
            ),
            "MLP-field query": lambda: mlp_field.query(pos),
            "  of it grid_sample": lambda: F.grid_sample(
                mlp_field.bev, grid, mode="bilinear", align_corners=False
            ),
            "  of it MLP": lambda: mlp_field.mlp(feat),
            "  of it SWGMM.from_raw": lambda: SWGMM.from_raw(raw, K_COMPONENTS),
            "GridField query": lambda: cheap.query(pos),
            "contains": lambda: mlp_field.contains(pos),
            "reweighted_modes (torch step)": lambda: reweighted_modes(
                prior, speed, speed, 1e-4, 0.0178
            ),
            "SWGMM.product_with_gaussian": lambda: prior.product_with_gaussian(
                speed, speed, 1e-4, 0.0178
            ),
        }
        for name, fn in pieces.items():
            print(f"per step: {name:34s} {1e3 * median_ms(fn, args.runs):7.1f} us")

        # Per-op overhead: what a trivial op on a (P·k,) tensor costs right now, and how many
        # aten ops one scene runs (torch.profiler counts them).
        x = torch.ones(num_roll, dtype=torch.float64)
        op_us = 1e3 * median_ms(lambda: x + x, args.runs * 10)
        for name, fld in (("MLP field", mlp_field), ("GridField", cheap)):
            n_ops = count_ops(lambda f=fld: predict_trajectories(f, obs, dt_s, horizon, k))
            print(
                f"EgoNeMo-HMP on {name}: {n_ops / horizon:.0f} aten ops per step "
                f"(a trivial op costs {op_us:.2f} us now)"
            )

        flops = floor_flops(num_roll, horizon)
        a = torch.randn(num_roll, CHANNELS)
        w = torch.randn(CHANNELS, HIDDEN[0])
        gemm_ms = median_ms(lambda: a @ w, args.runs)
        rate = 2.0 * num_roll * CHANNELS * HIDDEN[0] / (gemm_ms * 1e-3)
        print(
            f"floor: {flops / 1e6:.1f} MFLOP per scene; at the measured "
            f"{rate / 1e9:.0f} GFLOP/s of a ({num_roll}x{CHANNELS})@({CHANNELS}x{HIDDEN[0]}) "
            f"matmul that is {1e3 * flops / rate:.3f} ms"
        )


if __name__ == "__main__":
    main()
