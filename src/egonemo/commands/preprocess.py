"""``egonemo preprocess``: a dataset folder (JRDB layout, synthetic world, or SiT) to a cache of
scan records, one shard per sequence plus a manifest; a rerun redoes only what changed."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from egonemo.commands._common import add_config_arguments, resolve_config

MAX_WARNINGS_SHOWN = 20


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "preprocess", help="turn JRDB/SiT sequences into cached training records"
    )
    parser.add_argument(
        "--data",
        required=True,
        type=Path,
        metavar="DIR",
        help="dataset folder (holding JRDB split roots, or a SiT root)",
    )
    parser.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="CACHE",
        help="cache folder (shards/ and manifest.json)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="sequences processed in parallel (0: one per CPU core)",
    )
    parser.add_argument(
        "--scan-every",
        type=int,
        dest="records_scan_every",
        metavar="K",
        help="a record every K-th frame (config key records.scan_every)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from egonemo.data.preprocess import PreprocessConfig, preprocess

    cfg = resolve_config(PreprocessConfig, args, flags=["records.scan_every"])
    workers = args.workers if args.workers > 0 else (os.cpu_count() or 1)
    summary = preprocess(args.data, args.out, cfg, workers=workers, progress=not args.no_progress)
    print(
        f"sequences: {len(summary.processed)} processed, {len(summary.skipped)} current "
        f"(skipped), {len(summary.failed)} failed"
    )
    print(f"scan records: {summary.num_records}   motion samples in crops: {summary.num_samples}")
    print(f"warnings: {len(summary.warnings)}   time: {summary.elapsed_s:.1f} s")
    for line in summary.warnings[:MAX_WARNINGS_SHOWN]:
        print(f"  warning: {line}")
    if len(summary.warnings) > MAX_WARNINGS_SHOWN:
        print(
            f"  ... {len(summary.warnings) - MAX_WARNINGS_SHOWN} more in {args.out}/manifest.json"
        )
    for key, error in summary.failed.items():
        print(f"  failed: {key}: {error}")
    return 1 if summary.failed and not summary.processed and not summary.skipped else 0
