"""``egonemo simulate``: write a synthetic multi-location dataset in JRDB's on-disk format."""

from __future__ import annotations

import argparse
import time

from egonemo.commands._common import add_config_arguments, resolve_config

FLAGS = (
    "out",
    "locations",
    "sequences_per_location",
    "duration_s",
    "seed",
    "workers",
    "lidar_every",
    "pcd_format",
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "simulate", help="write a synthetic dataset (layouts, crowds, LiDAR) in JRDB format"
    )
    parser.add_argument("--out", help="output folder")
    parser.add_argument("--locations", type=int, help="number of places")
    parser.add_argument(
        "--sequences-per-location",
        dest="sequences_per_location",
        type=int,
        help="recordings per place",
    )
    parser.add_argument("--duration-s", dest="duration_s", type=float, help="seconds per sequence")
    parser.add_argument("--seed", type=int, help="master seed (same seed, same bytes)")
    parser.add_argument("--workers", type=int, help="sequences simulated in parallel")
    parser.add_argument(
        "--lidar-every", dest="lidar_every", type=int, help="a point cloud every N frames"
    )
    parser.add_argument(
        "--pcd-format",
        dest="pcd_format",
        choices=["ascii", "binary", "binary_compressed"],
        help="PCD encoding",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace a world in --out that was simulated with another config",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from egonemo.sim.world import (
        SimulateConfig,
        finished_sequences,
        plan_dataset,
        simulate_dataset,
    )

    cfg = resolve_config(SimulateConfig, args, FLAGS)
    specs, splits = plan_dataset(cfg)
    if finished := len(finished_sequences(cfg)):
        print(f"resuming: {finished} of {len(specs)} sequences are already simulated in {cfg.out}")
    start = time.perf_counter()
    bar = tqdm(total=len(specs), unit="seq", disable=args.no_progress)
    people = 0

    def progress(stats: object) -> None:
        nonlocal people
        people += getattr(stats, "people", 0)
        bar.set_postfix_str(getattr(stats, "sequence", ""))
        bar.update(1)

    simulate_dataset(cfg, progress=progress, force=args.force)
    bar.close()
    print(
        f"wrote {len(specs)} sequences ({len(splits['train'])} train, "
        f"{len(splits['test_known'])} known-location test, "
        f"{len(splits.get('test_unknown_locations', []))} at unseen locations of trained "
        f"families, {len(splits.get('test_unknown_families', []))} of held-out families "
        f"{'/'.join(splits.get('families', {}).get('held_out', [])) or '(none)'}) "
        f"with {people} people to {cfg.out} in {time.perf_counter() - start:.1f} s"
    )
    print(
        f"splits: {cfg.out}/splits.yaml; look at one: egonemo plot scene {cfg.out} "
        f"{specs[0].name} --frame 0 --out scene.png"
    )
    return 0
