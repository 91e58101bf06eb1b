"""``egonemo benchmark``: every table of the paper's comparison on one dataset, resumably."""

from __future__ import annotations

import argparse
import shlex
import sys

from egonemo.commands._common import add_config_arguments, resolve_config


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "benchmark",
        help="the paper's tables: EgoNeMo against NeMo-map, CLiFF-map and BFF",
        description="Train, score and tabulate everything the paper compares, on one dataset. "
        "A rerun reuses every finished run and cell whose settings are unchanged.",
    )
    parser.add_argument("--data", metavar="DIR", help="a dataset (synthetic or JRDB) or a cache")
    parser.add_argument("--out", metavar="DIR", help="folder for runs, cells and the report")
    parser.add_argument("--sit", metavar="DIR", help="a SiT dataset scored as never seen")
    parser.add_argument("--quick", action="store_true", default=None, help="minutes, not hours")
    parser.add_argument("--seeds", type=int, metavar="N", help="training runs per variant")
    parser.add_argument("--tables", nargs="+", metavar="TABLE", help="only these tables")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from egonemo.benchmark import BenchmarkConfig, run_benchmark

    cfg = resolve_config(
        BenchmarkConfig, args, flags=("data", "out", "sit", "quick", "seeds", "tables")
    )
    command = "egonemo " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["benchmark"] else ""
    result = run_benchmark(cfg, command)
    print(result.markdown.read_text())
    print(
        f"wrote {result.markdown}, {result.csv} and {result.html} "
        f"({len(result.computed)} cells computed, {len(result.reused)} reused)"
    )
    return 0
