"""Inference cost of EgoNeMo's networks on this CPU: eager and optimised latency against the floor.

    PYTHONPATH=src python benchmarks/bench_model.py [--threads 1 2] [--repeats 40] [--profile]

Networks: ``paper`` (the paper-size "Ours": [64, 128, 256] backbone at 0.2 m, 64-wide heads),
``lean`` (the packaged ``egonemo-synth``) and ``edge`` (the packaged ``egonemo-synth-edge``,
``configs/pretrained-edge.yaml``); the packaged ones with their shipped weights, the paper's
with random ones (the cost does not depend on them). The workload is the paper's "one scan +
100 queries": :meth:`MoDEstimator.estimate` of one scan (by default a synthetic 36k-point room
scan, about 30k of its points in the 20 m crop, as the simulator's JRDB-rig scans of rooms:
34–38k points, ~90 % in the crop; ``--scan FILE`` times a scan of your own, ``.pcd``, ``.npy``
or KITTI ``.bin`` in the base frame), the motion
head at 100 positions, and the frequency map; the figure without the frequency map is printed
too. ``eager`` runs the modules as trained, ``optimised`` the inference form
(:mod:`egonemo.model.inference`, what ``MoDEstimator`` runs), alternating in rounds within one
run; their outputs are compared.

The floor is the arithmetic at this CPU's matmul rate: FLOPs (``FlopCounterMode``: matmuls and
convolutions, 2 per multiply-add) ÷ the GFLOP/s of a 2048² float32 ``torch.mm`` at the same
thread count, measured in the same run. ``--profile`` splits the optimised forward into its
stages, each with its FLOPs and the bytes it must move (inputs, outputs and weights of its
layers), against the larger of its compute floor and its memory floor (bytes ÷ the bandwidth of
a large copy, measured in the same run).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn
from torch.utils.flop_counter import FlopCounterMode

from egonemo.config import load_config
from egonemo.model.estimator import LidarMoDField, MoDEstimator
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig, preset
from egonemo.pretrained import PRETRAINED
from egonemo.train.run import TrainConfig

ROOT = Path(__file__).resolve().parents[1]
QUERIES = 100


def synthetic_scan(n: int, gen: torch.Generator) -> torch.Tensor:
    """(n, 4) points of a room-sized scan: half floor within 12 m (density ∝ 1/r, as a
    LiDAR's rings), a third walls, the rest clutter, in azimuth order (as a spinning LiDAR
    writes them, so that neighbouring points share pillars)."""
    n_floor, n_wall = n // 2, n // 3
    n_clutter = n - n_floor - n_wall
    r = 12 * torch.rand(n_floor, generator=gen)
    a = 2 * math.pi * torch.rand(n_floor, generator=gen)
    floor = torch.stack([r * a.cos(), r * a.sin(), torch.full_like(r, -0.72)], 1)
    t = torch.rand(n_wall, generator=gen) * 30 - 15
    side = torch.where(torch.rand(n_wall, generator=gen) < 0.5, -3.0, 4.0)
    walls = torch.stack([t, side, torch.rand(n_wall, generator=gen) * 3 - 0.7], 1)
    clutter = (torch.rand(n_clutter, 3, generator=gen) * 2 - 1) * torch.tensor([9.9, 9.9, 1.5])
    xyz = torch.cat([floor, walls, clutter])
    xyz = xyz[torch.argsort(torch.atan2(xyz[:, 1], xyz[:, 0]))]
    return torch.cat([xyz, torch.rand(n, 1, generator=gen)], 1)


def network(name: str) -> tuple[EgoNeMo, EgoNeMoConfig, str]:
    """The model, its config and where its weights came from."""
    if name == "paper":
        cfg = preset("motion-gs-freq-pni")
        return _with_statistics(EgoNeMo(cfg.model)), cfg, "random weights"
    packaged = {"lean": "egonemo-synth", "edge": "egonemo-synth-edge"}[name]
    if packaged in PRETRAINED:
        est = MoDEstimator.pretrained(packaged, device="cpu", optimize=False)
        return est.model, est.config, f"packaged {packaged}"
    cfg = load_config(TrainConfig, ROOT / "configs" / "pretrained-edge.yaml").experiment
    return _with_statistics(EgoNeMo(cfg.model)), cfg, "random weights (not packaged yet)"


def _with_statistics(model: EgoNeMo) -> EgoNeMo:
    """Trained-looking BatchNorm statistics, so that folding them is exercised."""
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, nn.modules.batchnorm._BatchNorm):
                assert m.running_mean is not None and m.running_var is not None
                m.running_mean.copy_(0.2 * torch.randn(m.running_mean.shape, generator=gen))
                m.running_var.copy_(0.5 + torch.rand(m.running_var.shape, generator=gen))
    return model.eval()


def timed(fn: Callable[[], object], repeats: int, warmup: int = 3) -> tuple[float, float]:
    """Median and minimum wall time in ms."""
    return summary(timed_all(fn, repeats, warmup))


def timed_all(fn: Callable[[], object], repeats: int, warmup: int = 3) -> list[float]:
    """Every wall time in ms."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    return times


def summary(times_ms: list[float]) -> tuple[float, float]:
    """Median and minimum."""
    return statistics.median(times_ms), min(times_ms)


def matmul_gflops() -> float:
    """Best-of-10 GFLOP/s of a 2048² float32 matmul at the current thread count."""
    n = 2048
    a, b, c = torch.randn(n, n), torch.randn(n, n), torch.empty(n, n)
    _, best_ms = timed(lambda: torch.mm(a, b, out=c), 10)
    return 2 * n**3 / (best_ms * 1e-3) / 1e9


def copy_gbps() -> float:
    """Best-of-10 GB/s (read + write) of copying 64 MB."""
    src, dst = torch.randn(16 * 2**20), torch.empty(16 * 2**20)
    _, best_ms = timed(lambda: dst.copy_(src), 10)
    return 2 * src.numel() * 4 / (best_ms * 1e-3) / 1e9


def full_query(est: MoDEstimator, points: np.ndarray, xy: np.ndarray, freq: bool) -> None:
    field = est.estimate(points)
    field.query(xy)
    if freq:
        field.frequency_map()


def flops_of(fn: Callable[[], object]) -> tuple[float, dict[str, float]]:
    """Total FLOPs of ``fn`` and per top-level module (by class name)."""
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        fn()
    per = {k: float(sum(v.values())) for k, v in counter.get_flop_counts().items()}
    return float(counter.get_total_flops()), per


def output_difference(
    eager: MoDEstimator, fast: MoDEstimator, points: np.ndarray, xy: np.ndarray
) -> float:
    """Largest absolute difference of the BEV, the frequency map and the mixture parameters."""
    a, b = eager.estimate(points), fast.estimate(points)
    diffs = [
        (a.bev - b.bev).abs().max().item(),
        (a.frequency_map() - b.frequency_map()).abs().max().item(),
    ]
    for x, y in zip(a.query_arrays(xy) or (), b.query_arrays(xy) or (), strict=True):
        diffs.append(float(np.abs(x - y).max()))
    return max(diffs)


def layer_bytes(module: nn.Module, run: Callable[[], object]) -> float:
    """Bytes the leaf layers of ``module`` read and write in ``run``: inputs, outputs, weights."""
    total = [0.0]

    def hook(m: nn.Module, inputs: tuple[Tensor, ...], output: Tensor) -> None:
        tensors = [t for t in inputs if isinstance(t, Tensor)] + [output]
        tensors += [p for p in m.parameters(recurse=False)]
        total[0] += sum(t.numel() * t.element_size() for t in tensors)

    leaves = [m for m in module.modules() if not list(m.children())]
    handles = [m.register_forward_hook(hook) for m in leaves]  # type: ignore[arg-type]
    try:
        with torch.no_grad():
            run()
    finally:
        for h in handles:
            h.remove()
    return total[0]


def profile(
    est: MoDEstimator, points: np.ndarray, xy: np.ndarray, repeats: int, gflops: float, gbps: float
) -> list[str]:
    """The optimised forward by stage: time, FLOPs, bytes and the distance to its floor."""
    model = est.inference_model
    cloud = torch.as_tensor(points)
    with torch.no_grad():
        pseudo = model.pillars([cloud]).contiguous(memory_format=torch.channels_last)  # type: ignore[misc]
        bev = model.encode([cloud])
    kept = int(
        ((cloud[:, :2].abs() < model.grid.half_extent_m).all(1)).sum()
    )  # z range is generous
    c_p = model.cfg.pillars.channels
    n_cells = model.grid.num_cells**2
    stages: list[tuple[str, Callable[[], object], float, float]] = []

    def stage(name: str, fn: Callable[[], object], flops: float, nbytes: float) -> None:
        stages.append((name, fn, flops, nbytes))

    stage(
        "pillars (decorate, PFN, max into the canvas)",
        lambda: model.pillars([cloud]),  # type: ignore[misc]
        2.0 * kept * 9 * c_p,
        len(points) * 16 + n_cells * c_p * 4,
    )

    def layers_stage(name: str, module: nn.Module, fn: Callable[[], object]) -> None:
        """A stage of layers: FLOPs counted, bytes from the layers' hooks."""
        stage(name, fn, flops_of(fn)[0], layer_bytes(module, fn))

    layers_stage("backbone (convs, upsampling)", model.backbone, lambda: model.backbone(pseudo))
    if model.frequency_head is not None:
        layers_stage(
            "frequency head (+ sigmoid)", model.frequency_head, lambda: model.frequency(bev)
        )
    mh_flops, _ = flops_of(lambda: LidarMoDField(model, bev).query(xy))
    c = bev.shape[1]
    mlp_bytes = sum(p.numel() * 4 for p in model.motion_head.parameters())
    stage(
        f"motion head ({QUERIES} queries: table, bilinear, MLP, mixture)",
        lambda: LidarMoDField(model, bev).query(xy),
        mh_flops,
        n_cells * c * 4 + QUERIES * 4 * c * 4 + mlp_bytes,
    )
    total_ms, _ = timed(lambda: full_query(est, points, xy, True), repeats)
    lines = [
        "| stage | median ms | GFLOP | MB moved | floor ms | × floor |",
        "|---|---|---|---|---|---|",
    ]
    used = 0.0
    with torch.no_grad():
        for name, fn, flops, nbytes in stages:
            ms, _ = timed(fn, repeats)
            used += ms
            floor = max(flops / gflops / 1e6, nbytes / gbps / 1e6)
            lines.append(
                f"| {name} | {ms:.2f} | {flops / 1e9:.4f} | {nbytes / 1e6:.2f} | {floor:.3f} | "
                f"{ms / floor:.1f} |"
            )
    lines.append(
        f"| the rest (input copy, dispatch, Python) | {max(total_ms - used, 0.0):.2f} | | | | |"
    )
    lines.append(f"| **total** | {total_ms:.2f} | | | | |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", nargs="+", default=["paper", "lean", "edge"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--points", type=int, default=36_000, help="synthetic scan size")
    parser.add_argument("--scan", type=Path, help="time this scan (.pcd, .npy, .bin) instead")
    parser.add_argument("--repeats", type=int, default=20, help="runs per round")
    parser.add_argument("--rounds", type=int, default=5, help="eager/optimised alternations")
    parser.add_argument("--profile", action="store_true", help="also time each stage")
    args = parser.parse_args()
    gen = torch.Generator().manual_seed(0)
    if args.scan is not None:
        from egonemo.data.user_scan import read_scan

        points = np.ascontiguousarray(read_scan(args.scan), dtype=np.float32)
    else:
        points = synthetic_scan(args.points, gen).numpy()
    xy = np.random.default_rng(0).uniform(-10, 10, (QUERIES, 2))
    inside = int((np.abs(points[:, :2]) < 10.0).all(1).sum())
    print(
        f"torch {torch.__version__}, {os.cpu_count()} CPUs, a {len(points)}-point scan "
        f"({inside} in the crop), {QUERIES} queries; median (min) of {args.rounds} × {args.repeats}"
    )
    rows = [
        "| network | threads | GFLOP | floor | eager | optimised | × floor | optimised, no "
        "frequency map | max difference |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    profiles: list[str] = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        gflops, gbps = matmul_gflops(), copy_gbps()
        print(f"{threads} thread(s): matmul {gflops:.0f} GFLOP/s, copy {gbps:.1f} GB/s", flush=True)
        for name in args.networks:
            model, cfg, source = network(name)
            eager = MoDEstimator.from_model(model, cfg, "cpu", optimize=False)
            fast = MoDEstimator.from_model(model, cfg, "cpu")
            flops, _ = flops_of(lambda: full_query(fast, points, xy, True))  # noqa: B023
            floor_ms = flops / gflops / 1e6
            # Eager and optimised alternate in rounds: a shared VM's speed drifts by tens of
            # per cent over minutes, and a ratio is only fair within one stretch of time.
            eager_t: list[float] = []
            fast_t: list[float] = []
            nofreq_t: list[float] = []
            for _ in range(args.rounds):
                eager_t += timed_all(lambda: full_query(eager, points, xy, True), args.repeats)  # noqa: B023
                fast_t += timed_all(lambda: full_query(fast, points, xy, True), args.repeats)  # noqa: B023
                nofreq_t += timed_all(lambda: full_query(fast, points, xy, False), args.repeats)  # noqa: B023
            eager_ms, fast_ms, no_freq = (summary(t) for t in (eager_t, fast_t, nofreq_t))
            diff = output_difference(eager, fast, points, xy)
            params = sum(p.numel() for p in model.parameters())
            rows.append(
                f"| {name} ({params / 1e3:.0f}k parameters, {source}) | {threads} | "
                f"{flops / 1e9:.3f} | {floor_ms:.2f} ms | {eager_ms[0]:.2f} ({eager_ms[1]:.2f}) ms "
                f"| {fast_ms[0]:.2f} ({fast_ms[1]:.2f}) ms | {fast_ms[0] / floor_ms:.2f} | "
                f"{no_freq[0]:.2f} ({no_freq[1]:.2f}) ms | {diff:.1e} |"
            )
            print(rows[-1], flush=True)
            if args.profile:
                profiles += [f"\n{name}, {threads} thread(s), optimised:", ""]
                profiles += profile(fast, points, xy, args.repeats, gflops, gbps)
    print("\n" + "\n".join(rows))
    if profiles:
        print("\n".join(profiles))


if __name__ == "__main__":
    main()
