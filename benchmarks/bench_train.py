"""Training throughput of the EgoNeMo network on this CPU, against its fp32 GEMM floor.

    PYTHONPATH=src python benchmarks/bench_train.py [--models paper paper-bf16 demo-v1 demo-full
        demo-fp32 demo] [--threads 1 2] [--batch 8] [--steps 6] [--cache CACHE_DIR] [--compile]
        [--profile]

One training step is what ``EgoNeMoModule.training_step`` plus Lightning's optimiser loop do:
``zero_grad``, ``EgoNeMo.forward`` (model in train mode), ``EgoNeMo.compute_losses`` (motion
NLL + PNi frequency loss + the auxiliary heading term), ``backward`` and an ``AdamW`` step.
Models (all from the ``motion-gs-freq-pni`` preset, each with the auxiliary heading head of
the training runs: ``experiment.model.motion_head.heading_aux_bins=8`` and
``experiment.loss.heading_aux_weight=1.0``):

* ``paper``: the preset's full-size defaults (backbone 64-128-256, layers 3-5-5), float32;
  ``paper-bf16`` the same with ``model.precision=bfloat16``;
* ``demo``: with ``egonemo.demo.DEMO_MODEL``, the demo's narrow network and CPU recipe (a
  4-block backbone 32-64-64-64 with layers 1-2-2-2 and 16 up channels, stride 8, run at 0.4 m
  with ``model.backbone.output_stride=2``; ``precision: auto``, i.e. bfloat16 where the CPU
  multiplies it natively); ``demo-fp32`` and ``demo-bf16`` the same in float32 and in bfloat16
  whatever the CPU; ``demo-full`` is ``demo-fp32`` at the full 0.2 m resolution
  (``output_stride=1``, the demo's network until commit cd53ce7);
* ``demo-v1``: the demo's earlier network (3 blocks 32-64-64 of 2 convs, 32 up channels, full
  resolution), float32.

Every model's convolutions run channels-last (``EgoNeMo`` sets it).

Input: with ``--cache``, real records of a preprocessed cache (``ScanRecordDataset`` with the
default ``DatasetConfig``: random rotation and grid sampling, then ``model_collate``); the
time to produce one dataset item is measured too, in this process with one torch thread (as a
DataLoader worker runs), and compared with the step time per scan. Without ``--cache``: B
synthetic scans (``bench_model.synthetic_scan``, ``--points`` points each) with
``--samples`` random motion samples in the 20 m crop (speeds 0-2 m/s, headings 0-2π), a
random frequency map and visibility mask. Batches are built before timing, so the step time
excludes data loading.

For each model and thread count (``torch.set_num_threads``): 2 warm-up steps, then the median
over ``--steps`` timed steps. FLOPs are counted with ``torch.utils.flop_counter.FlopCounterMode``
over the forward (incl. losses) and the backward of one step: matmuls and convolutions, 2
FLOPs per multiply-add (scatter, BatchNorm, elementwise work and the optimiser are not
counted). The floor is the same FLOPs at the CPU's fp32 GEMM rate, measured in the same run
at the same thread count (median of ``--gemm-repeats`` ``--gemm-size``² matmuls): the ratio
measured/floor says how far the step is from running at matmul speed.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from bench_model import synthetic_scan
from egonemo.data.dataset import DatasetConfig, ScanRecordDataset
from egonemo.demo import DEMO_MODEL
from egonemo.model.backbone import backbone_receptive_field
from egonemo.model.batch import Batch, ScanSample, collate
from egonemo.model.network import EgoNeMo, Outputs
from egonemo.model.presets import EgoNeMoConfig
from egonemo.train.data import model_collate
from egonemo.train.run import resolve_train_config

PRESET = "motion-gs-freq-pni"

#: The auxiliary heading head of the training runs, added to every model.
HEADING_AUX = (
    "experiment.model.motion_head.heading_aux_bins=8",
    "experiment.loss.heading_aux_weight=1.0",
)

#: The demo's network and recipe in float32 (the 4-block backbone, vector headings...).
DEMO_FP32 = (*DEMO_MODEL, "experiment.model.precision=float32")
DEMO_BF16 = (*DEMO_MODEL, "experiment.model.precision=bfloat16")

#: The demo's network at the full 0.2 m resolution (the demo's until commit cd53ce7), float32.
DEMO_FULL = (*DEMO_FP32, "experiment.model.backbone.output_stride=1")

#: The demo's earlier network: 3 blocks of 2 convs (32-64-64, 32 up channels), float32.
DEMO_V1 = (
    *DEMO_FULL,
    "experiment.model.backbone.block_channels=[32, 64, 64]",
    "experiment.model.backbone.block_layers=[2, 2, 2]",
    "experiment.model.backbone.up_channels=32",
)

MODELS: dict[str, tuple[str, ...]] = {
    "paper": (),
    "paper-bf16": ("experiment.model.precision=bfloat16",),
    "demo-v1": DEMO_V1,
    "demo-full": DEMO_FULL,
    "demo-fp32": DEMO_FP32,
    "demo-bf16": DEMO_BF16,
    "demo": DEMO_MODEL,
}
"""Model name → ``--set`` overrides on top of the preset (plus :data:`HEADING_AUX`)."""

WARMUP_STEPS = 2
STAGES = ("forward", "losses", "backward", "optimiser")


def model_config(name: str) -> EgoNeMoConfig:
    """The experiment config of a benchmark model, resolved as ``egonemo train`` does."""
    overrides = [*MODELS[name], *HEADING_AUX]
    return resolve_train_config(PRESET, "points", None, overrides).experiment


# --------------------------------------------------------------------------- inputs


def synthetic_sample(
    points: int, samples: int, cfg: EgoNeMoConfig, gen: torch.Generator
) -> ScanSample:
    """One synthetic scan with motion samples, a frequency map and a visibility mask."""
    grid = cfg.model.grid
    xy = (torch.rand(samples, 2, generator=gen) * 2 - 1) * grid.half_extent_m
    speed = 2 * torch.rand(samples, generator=gen)
    heading = 2 * math.pi * torch.rand(samples, generator=gen)
    n = grid.num_cells
    return ScanSample(
        points=synthetic_scan(points, gen),
        motion=torch.cat([xy, speed[:, None], heading[:, None]], dim=1),
        frequency_score=torch.rand(n, n, generator=gen),
        visible=torch.rand(n, n, generator=gen) < 0.6,
    )


@dataclass
class Inputs:
    """The batches every step cycles through, and what producing them cost."""

    batches: list[Batch]
    description: str
    item_ms: float | None = None
    """Mean ms to produce one dataset item (None for synthetic input)."""
    collate_ms: float | None = None
    """Mean ms of ``model_collate`` per batch."""


def synthetic_inputs(args: argparse.Namespace, cfg: EgoNeMoConfig) -> Inputs:
    gen = torch.Generator().manual_seed(0)
    batch = collate(
        [synthetic_sample(args.points, args.samples, cfg, gen) for _ in range(args.batch)]
    )
    return Inputs(
        [batch],
        f"synthetic: {args.batch} different scans of {args.points} points (40 m radius) and "
        f"{args.samples} motion samples each (random frequency map and visibility mask), "
        "the same batch every step",
    )


def cache_inputs(args: argparse.Namespace) -> Inputs:
    dataset = ScanRecordDataset(args.cache, DatasetConfig())
    if len(dataset) == 0:
        raise SystemExit(f"{args.cache}: no training records")
    previous = torch.get_num_threads()
    torch.set_num_threads(1)  # as in a DataLoader worker
    dataset[0]  # opens the first shard
    item_times, collate_times, batches = [], [], []
    index = 0
    for _ in range(WARMUP_STEPS + args.steps):
        items = []
        for _ in range(args.batch):
            start = time.perf_counter()
            items.append(dataset[index % len(dataset)])
            item_times.append(time.perf_counter() - start)
            index += 1
        start = time.perf_counter()
        batches.append(model_collate(items))
        collate_times.append(time.perf_counter() - start)
    torch.set_num_threads(previous)
    points = statistics.mean(len(p) for b in batches for p in b.points or [])
    samples = statistics.mean(float(b.motion_mask.sum()) / len(b.motion_mask) for b in batches)
    return Inputs(
        batches,
        f"cache {args.cache}: {len(dataset)} training records, {len(batches)} batches of "
        f"{args.batch} (items {index} read in order, wrapping), mean {points:.0f} points and "
        f"{samples:.0f} motion samples (after grid sampling) per scan",
        item_ms=1e3 * statistics.mean(item_times),
        collate_ms=1e3 * statistics.mean(collate_times),
    )


# --------------------------------------------------------------------------- measuring


def gemm_gflops(size: int, repeats: int) -> float:
    """The median fp32 ``size × size @ size × size`` rate at the current thread count."""
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(size, size, generator=gen)
    b = torch.randn(size, size, generator=gen)
    out = torch.empty(size, size)
    torch.mm(a, b, out=out)  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b, out=out)
        times.append(time.perf_counter() - start)
    return 2 * size**3 / statistics.median(times) / 1e9


@dataclass
class FlopCount:
    forward: int
    backward: int
    forward_by_module: dict[str, int] = field(default_factory=dict)

    @property
    def train(self) -> int:
        return self.forward + self.backward


def count_flops(model: EgoNeMo, cfg: EgoNeMoConfig, batch: Batch) -> FlopCount:
    """Matmul and conv FLOPs of one step's forward (with losses) and backward."""
    fwd = FlopCounterMode(display=False)
    with fwd:
        losses = model.compute_losses(model(batch), batch, cfg.loss)
    bwd = FlopCounterMode(display=False)
    with bwd:
        losses.total.backward()
    model.zero_grad(set_to_none=True)
    by_module = {
        name.split(".", 1)[1]: sum(counts.values())
        for name, counts in fwd.get_flop_counts().items()
        if name.count(".") == 1 and name.startswith("EgoNeMo.")
    }
    return FlopCount(fwd.get_total_flops(), bwd.get_total_flops(), by_module)


Step = Callable[[Batch], dict[str, float]]


def make_step(model: EgoNeMo, forward: Callable[[Batch], Outputs], cfg: EgoNeMoConfig) -> Step:
    """One full training step (stage times in seconds) on ``model`` through ``forward``."""
    opt = torch.optim.AdamW(
        model.parameters(), lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay
    )

    def step(batch: Batch) -> dict[str, float]:
        t0 = time.perf_counter()
        outputs = forward(batch)
        t1 = time.perf_counter()
        losses = model.compute_losses(outputs, batch, cfg.loss)
        t2 = time.perf_counter()
        losses.total.backward()
        t3 = time.perf_counter()
        opt.step()
        opt.zero_grad(set_to_none=True)
        t4 = time.perf_counter()
        return {"forward": t1 - t0, "losses": t2 - t1, "backward": t3 - t2, "optimiser": t4 - t3}

    return step


@dataclass
class Row:
    model: str
    variant: str
    threads: int
    flops: FlopCount
    batch: int
    gemm: float
    step_s: float = math.nan
    warmup_s: list[float] = field(default_factory=list)
    stages_s: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    profile: str | None = None


def run_variant(
    base: EgoNeMo,
    cfg: EgoNeMoConfig,
    variant: str,
    inputs: Inputs,
    args: argparse.Namespace,
    row: Row,
) -> None:
    """Warm up, time ``--steps`` steps and optionally profile one, filling ``row``."""
    model = copy.deepcopy(base).train()
    forward: Callable[[Batch], Outputs] = model
    if "compile" in variant:
        torch._dynamo.reset()
        forward = torch.compile(model)
    step = make_step(model, forward, cfg)
    batches = inputs.batches
    try:
        for i in range(WARMUP_STEPS):
            start = time.perf_counter()
            step(batches[i % len(batches)])
            row.warmup_s.append(time.perf_counter() - start)
        totals, stages = [], []
        for i in range(args.steps):
            start = time.perf_counter()
            stage = step(batches[(WARMUP_STEPS + i) % len(batches)])
            totals.append(time.perf_counter() - start)
            stages.append(stage)
        row.step_s = statistics.median(totals)
        row.stages_s = {s: statistics.median(t[s] for t in stages) for s in STAGES}
        if args.profile:
            from torch.profiler import ProfilerActivity, profile

            with profile(activities=[ProfilerActivity.CPU]) as prof:
                step(batches[0])
            row.profile = prof.key_averages().table(
                sort_by="self_cpu_time_total", row_limit=args.profile_rows
            )
    except Exception as err:  # a failed torch.compile is reported, not fatal
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        row.error = f"{type(err).__name__}: {first[:300]}"


# --------------------------------------------------------------------------- report


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def print_models(configs: dict[str, EgoNeMoConfig], models: dict[str, EgoNeMo]) -> None:
    print(
        "| model | parameters | pillars | backbone channels | layers | up / out | "
        "receptive field | resolution | frequency head |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name, cfg in configs.items():
        m = cfg.model
        bb = m.backbone
        params = sum(p.numel() for p in models[name].parameters())
        rf = backbone_receptive_field(bb.block_layers, bb.output_stride)
        fh = m.frequency_head
        print(
            f"| {name} | {params / 1e6:.3f} M | {m.pillars.channels} | "
            f"{'-'.join(map(str, bb.block_channels))} | {'-'.join(map(str, bb.block_layers))} | "
            f"{bb.up_channels} / {bb.out_channels} | {rf} cells = {rf * m.grid.cell_m:.1f} m | "
            f"{bb.output_stride * m.grid.cell_m:.1f} m | "
            f"{'-'.join(map(str, fh.channels)) if fh else 'none'} |"
        )


def print_flops(rows: Sequence[Row]) -> None:
    seen: set[str] = set()
    print(
        "\n| model | GFLOP/scan forward | GFLOP/scan backward | GFLOP/scan train | "
        "forward by module (GFLOP/scan) |"
    )
    print("|---|---|---|---|---|")
    for r in rows:
        if r.model in seen:
            continue
        seen.add(r.model)
        f, b = r.flops, r.batch
        parts = ", ".join(f"{k} {v / 1e9 / b:.3f}" for k, v in f.forward_by_module.items())
        print(
            f"| {r.model} | {f.forward / 1e9 / b:.3f} | {f.backward / 1e9 / b:.3f} | "
            f"{f.train / 1e9 / b:.3f} | {parts} |"
        )


def print_results(rows: Sequence[Row], inputs: Inputs) -> None:
    data = inputs.item_ms is not None
    head = (
        "| model | variant | threads | GFLOP/scan train | ms/step | scans/s | achieved GFLOP/s "
        "| GEMM GFLOP/s | floor ms/step | measured / floor |"
    )
    print("\n" + head + (" data / step per scan |" if data else ""))
    print("|---" * (10 + data) + "|")
    for r in rows:
        gflop_scan = r.flops.train / 1e9 / r.batch
        floor_ms = r.flops.train / (r.gemm * 1e9) * 1e3
        if r.error is not None:
            cells = f"failed: {r.error} | | | | {floor_ms:.1f} | |" + (" |" if data else "")
        else:
            achieved = r.flops.train / r.step_s / 1e9
            cells = (
                f"{r.step_s * 1e3:.1f} | {r.batch / r.step_s:.2f} | {achieved:.1f} | "
                f"{r.gemm:.1f} | {floor_ms:.1f} | {r.step_s * 1e3 / floor_ms:.1f}× |"
            )
            if data:
                assert inputs.item_ms is not None
                per_scan_ms = r.step_s * 1e3 / r.batch
                cells += f" {inputs.item_ms / per_scan_ms:.2f} |"
        print(f"| {r.model} | {r.variant} | {r.threads} | {gflop_scan:.3f} | {cells}")


def print_stages(rows: Sequence[Row]) -> None:
    print(
        "\nMedian ms per stage of a step, and the two warm-up steps (the first one of a "
        "compiled variant includes compiling):\n"
    )
    print("| model | variant | threads | " + " | ".join(STAGES) + " | warm-up steps |")
    print("|---" * (4 + len(STAGES)) + "|")
    for r in rows:
        if r.error is not None:
            continue
        stages = " | ".join(f"{r.stages_s[s] * 1e3:.1f}" for s in STAGES)
        warm = ", ".join(f"{w * 1e3:.0f}" for w in r.warmup_s)
        print(f"| {r.model} | {r.variant} | {r.threads} | {stages} | {warm} |")


def compare_variants(rows: Sequence[Row]) -> None:
    eager = {(r.model, r.threads): r for r in rows if r.variant == "eager" and r.error is None}
    lines = []
    for r in rows:
        base = eager.get((r.model, r.threads))
        if r.variant == "eager" or base is None:
            continue
        if r.error is not None:
            lines.append(f"- {r.model}, {r.threads} threads, {r.variant}: failed ({r.error})")
        else:
            change = r.step_s / base.step_s - 1
            lines.append(
                f"- {r.model}, {r.threads} threads, {r.variant}: {r.step_s * 1e3:.1f} ms/step "
                f"vs eager {base.step_s * 1e3:.1f} ({change:+.0%})"
            )
    if lines:
        print("\nVariants against eager (same run):\n")
        print("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", choices=list(MODELS), default=list(MODELS))
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--cache", type=Path, default=None, help="a preprocessed cache")
    parser.add_argument("--points", type=int, default=30_000, help="per synthetic scan")
    parser.add_argument("--samples", type=int, default=300, help="motion samples per scan")
    parser.add_argument("--compile", action="store_true", help="also torch.compile")
    parser.add_argument("--profile", action="store_true", help="top ops of one step per row")
    parser.add_argument("--profile-rows", type=int, default=15)
    parser.add_argument("--gemm-size", type=int, default=2048)
    parser.add_argument("--gemm-repeats", type=int, default=5)
    args = parser.parse_args()
    if args.steps < 1 or args.batch < 1:
        parser.error("--steps and --batch must be positive")

    variants = ["eager"]
    if args.compile:
        variants.append("compile")

    configs = {name: model_config(name) for name in args.models}
    models = {}
    for name, cfg in configs.items():
        torch.manual_seed(0)
        models[name] = EgoNeMo(cfg.model).train()
    first_cfg = next(iter(configs.values()))
    inputs = cache_inputs(args) if args.cache else synthetic_inputs(args, first_cfg)

    rows: list[Row] = []
    for name, cfg in configs.items():
        torch.set_num_threads(max(args.threads))
        flops = count_flops(copy.deepcopy(models[name]), cfg, inputs.batches[0])
        for threads in args.threads:
            torch.set_num_threads(threads)
            for variant in variants:
                gemm = gemm_gflops(args.gemm_size, args.gemm_repeats)
                row = Row(name, variant, threads, flops, args.batch, gemm)
                run_variant(models[name], cfg, variant, inputs, args, row)
                rows.append(row)
                status = row.error or f"{row.step_s * 1e3:.1f} ms/step"
                print(f"[{name} {variant} {threads} threads: {status}]", flush=True)

    print("\n## Training throughput (`benchmarks/bench_train.py`)\n")
    print(
        f"Machine: {cpu_name()}, os.cpu_count() = {os.cpu_count()}, torch {torch.__version__}, "
        f"mkldnn available: {torch.backends.mkldnn.is_available()}, "
        f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} at the end.\n"
    )
    print(
        f"Input: {inputs.description}. Batch {args.batch}; {WARMUP_STEPS} warm-up steps, "
        f"median of {args.steps} timed steps (zero_grad, forward, compute_losses, backward, "
        f"AdamW step; train mode). Preset {PRESET}; every model has the auxiliary heading "
        f"head ({', '.join(HEADING_AUX)}).\n"
    )
    if inputs.item_ms is not None:
        print(
            f"Data loading (1 torch thread, this process): {inputs.item_ms:.1f} ms per dataset "
            f"item (record read, rotation, grid sampling), {inputs.collate_ms:.1f} ms per "
            f"model_collate of {args.batch}. 'data / step per scan' below is that item time "
            "over the step time per scan: above the number of DataLoader workers, data "
            "loading would be the bottleneck.\n"
        )
    print_models(configs, models)
    print(
        "\nFLOPs: FlopCounterMode over one step's forward (incl. losses) and backward, "
        "matmuls and convolutions only, 2 FLOPs per multiply-add. The floor is those FLOPs "
        f"at the fp32 GEMM rate measured in this run at the same thread count (median of "
        f"{args.gemm_repeats} {args.gemm_size}×{args.gemm_size} @ "
        f"{args.gemm_size}×{args.gemm_size} matmuls, measured right before each row)."
    )
    print_flops(rows)
    print_results(rows, inputs)
    print_stages(rows)
    compare_variants(rows)
    for r in rows:
        if r.profile is not None:
            print(f"\n### Top ops by self CPU time: {r.model}, {r.variant}, {r.threads} threads\n")
            print("```\n" + r.profile + "```")


if __name__ == "__main__":
    main()
