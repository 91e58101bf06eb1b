"""The model card's figures: a checkpoint on held-out families of an unseen-seed world, per rig.

For every sensor set-up in ``SETUPS`` this simulates the same small world (a seed the training
world never used; cafe and doorway held out, four trained families beside them for the floor's
training split), recorded by that set-up's LiDAR rig (same crowds, same robot: only the clouds
differ), and scores the checkpoint on its held-out families with ``egonemo evaluate``'s
code: cell NLL, 20° NLL, moving-sample NLL, floor, in-sample ceiling, share of the gap closed,
heading std, the symmetrised reading, the heading marginal and the 50 % / 90 % heading-region
coverage. The world is world v3 (what a scan cannot show drawn per place); ``--world-v2``
records it as world v2 (everyone keeps right), the world of the figures made before v3.
Worlds are kept under ``--worlds`` and reused (give ``--world-v2`` a folder of its own).

    NUMBA_NUM_THREADS=1 PYTHONPATH=src python benchmarks/pretrained_card.py \
        --checkpoint pretrained:egonemo-synth --worlds data/card-worlds [--out card.md]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from egonemo.config import load_config
from egonemo.datasets import ensure_cache
from egonemo.evaluate import CEILING, FLOOR, EvaluateConfig, SplitScore, evaluate
from egonemo.sim import crowd
from egonemo.sim.world import SimulateConfig, simulate_dataset

SEED = 7
"""The card world's seed (the pretrained world uses seed 0)."""

WORLD = [
    "locations=24",
    "sequences_per_location=2",
    "duration_s=16.0",
    f"seed={SEED}",
    "families=[cafe, doorway, corridor, sidewalk, lobby, plaza]",
    "splits.test_families=[cafe, doorway]",
    "splits.test_unknown_fraction=0.0",
    "splits.test_known_fraction=0.0",
    "crowd.max_walkers=45",
    "crowd.bursts.start_range_s=[0.0, 6.0]",
]
"""The card world: 8 places of the held-out families (16 sequences), 16 trained-family
places for the floor's training split."""

SETUPS: dict[str, list[str]] = {
    "jrdb (two VLP-16s, JRDB's mount)": [],
    "one VLP-16 (10 Hz)": ["sensors.rigs=[vlp16]"],
    "HDL-32E": ["sensors.rigs=[hdl32]"],
    "Ouster OS1-64": ["sensors.rigs=[os1-64]"],
    "two VLP-16s 0.4 m higher, tilted (1° std, uncorrected)": [
        "sensors.height_offset_range_m=[0.4, 0.4]",
        "sensors.tilt_std_deg=1.0",
    ],
    "two VLP-16s, sparse (azimuth step ×2, 10 % dropout)": [
        "sensors.azimuth_step_scale_range=[2.0, 2.0]",
        "sensors.dropout_range=[0.1, 0.1]",
    ],
}
"""Set-up name → simulator overrides (on top of ``WORLD``)."""

SPLIT = "test_unknown_families"

WORLD_V2 = [*WORLD, *crowd.WORLD_V2]
"""The card world as world v2 (everyone keeps right): the world of the figures made before
world v3 (``--world-v2``)."""


def world_for(folder: Path, overrides: list[str], workers: int, v2: bool = False) -> Path:
    """Simulate (or reuse) the card world under one set-up."""
    overrides = [f"out={folder}", f"workers={workers}", *(WORLD_V2 if v2 else WORLD), *overrides]
    simulate_dataset(load_config(SimulateConfig, overrides=overrides))
    return folder


def row(name: str, rows: list[SplitScore], method: str) -> str:
    by = {r.method: r for r in rows}
    ours, floor, ceiling = by[method], by[FLOOR], by[CEILING]
    below = floor.nll_moving - ours.nll_moving
    return (
        f"| {name} | {ours.nll:.2f} | {ours.nll_fixed_heading:.2f} | {ours.nll_moving:.2f} "
        f"| {floor.nll_moving:.2f} | {ceiling.nll_moving:.2f} | {below:+.2f} "
        f"| {100 * ours.gap_closed:.0f} % | {ours.heading_std_moving_deg:.0f}° "
        f"| {ours.heading_std_aligned_deg:.0f}° | {ours.nll_symmetrised_moving:.2f} "
        f"| {ours.nll_heading_moving:.2f} | {ours.heading_cover_50:.0%} / "
        f"{ours.heading_cover_90:.0%} | {ours.num_scans} / {ours.num_moving} |"
    )


def latency(checkpoint: str, cache: Path, rotations: int = 1, repeats: int = 40) -> list[str]:
    """Median wall time of one scan's estimate + 100 queries, per thread count."""
    import statistics

    import numpy as np
    import torch

    from egonemo.evaluate import split_records
    from egonemo.model.estimator import MoDEstimator
    from egonemo.pretrained import resolve_checkpoint

    est = MoDEstimator.from_checkpoint(
        resolve_checkpoint(checkpoint), device="cpu", rotations=rotations
    )
    points = np.asarray(split_records(cache, SPLIT)[0].points)
    xy = np.random.default_rng(0).uniform(-10, 10, (100, 2))
    lines = []
    for threads in (1, 2):
        torch.set_num_threads(threads)
        times = []
        for i in range(repeats + 5):
            start = time.perf_counter()
            est.estimate(points).query(xy)
            if i >= 5:  # warm-up
                times.append(time.perf_counter() - start)
        ms = 1e3 * statistics.median(times)
        lines.append(
            f"{threads} thread(s): {ms:.1f} ms per scan ({len(points)} points) + 100 queries"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, help="checkpoint or pretrained:NAME")
    parser.add_argument("--worlds", type=Path, required=True, help="folder for the card worlds")
    parser.add_argument("--setups", nargs="*", help="only these set-ups (indices into SETUPS)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scan-every", type=int, default=1)
    parser.add_argument(
        "--rotations", type=int, default=1, help="test-time turns per scan (1: single reading)"
    )
    parser.add_argument("--out", type=Path, help="also write the table here (markdown)")
    parser.add_argument("--latency", action="store_true", help="also time estimate + 100 queries")
    parser.add_argument(
        "--world-v2", action="store_true", help="the card world as world v2 (everyone keeps right)"
    )
    args = parser.parse_args()
    names = list(SETUPS)
    chosen = [names[int(i)] for i in args.setups] if args.setups else names
    lines = [
        f"Held-out families (cafe, doorway) of an unseen-seed world (seed {SEED}); "
        f"checkpoint `{args.checkpoint}`, {args.rotations} test-time rotation(s); "
        "moving = speed ≥ 0.3 m/s; below floor = floor − "
        "moving NLL (the target: ≥ 0.5 nat, gap ≥ 50 %).",
        "",
        "| sensor set-up | NLL | 20° NLL | moving NLL | floor | ceiling | below floor | gap "
        "closed | heading std | aligned | symmetrised | heading marginal (ln 2π = 1.84) | "
        "in 50 % / 90 % region | scans / moving samples |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in chosen:
        folder = args.worlds / f"setup-{names.index(name)}"
        start = time.perf_counter()
        world_for(folder, SETUPS[name], args.workers, args.world_v2)
        cache_dir = args.worlds / f"cache-{names.index(name)}"
        cache = ensure_cache(folder, cache_dir, workers=args.workers, progress=False)
        cfg = EvaluateConfig(
            checkpoints=(args.checkpoint,),
            names=("model",),
            data=str(cache),
            splits=(SPLIT,),
            reference=False,
            scan_every=args.scan_every,
            rotations=args.rotations,
        )
        rows = evaluate(cfg, progress=False)
        lines.append(row(name, rows, "model"))
        print(lines[-1], f"({time.perf_counter() - start:.0f} s)", flush=True)
    if args.latency:
        lines += ["", *latency(args.checkpoint, args.worlds / "cache-0", args.rotations)]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
