"""``egonemo preprocess``: a dataset folder (JRDB layout, synthetic world, or SiT) to a cache of
scan records, one shard per sequence plus a manifest; a rerun redoes only what changed."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from egonemo.commands._common import add_config_arguments, resolve_config

MAX_WARNINGS_SHOWN = 20
EXIT_SOME_FAILED = 3
"""Exit status when some sequences failed (the others are cached; see the summary)."""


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
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace a cache that was made from another dataset folder",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from egonemo.data.preprocess import PreprocessConfig, preprocess

    cfg = resolve_config(PreprocessConfig, args, flags=["records.scan_every"])
    workers = args.workers if args.workers > 0 else (os.cpu_count() or 1)
    summary = preprocess(
        args.data,
        args.out,
        cfg,
        workers=workers,
        progress=not args.no_progress,
        force=args.force,
        on_wait=lambda lock: print(f"waiting for another preprocess of {args.out} ({lock})"),
    )
    for key, problem in summary.damaged.items():
        print(f"  rebuilt: {key}: {problem}")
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
    if summary.failed:
        usable = len(summary.processed) + len(summary.skipped)
        print(
            f"{len(summary.failed)} of {len(summary.failed) + usable} sequences failed "
            f"(exit status {EXIT_SOME_FAILED}); the other {usable} are cached"
        )
        return EXIT_SOME_FAILED
    return 0
