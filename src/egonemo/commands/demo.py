"""``egonemo demo``: the whole method end to end on a synthetic world (see :mod:`egonemo.demo`)."""

from __future__ import annotations

import argparse

from egonemo.commands._common import add_config_arguments, resolve_config


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "demo",
        help="run the main job end to end and report what it did",
        description="Simulate a multi-location world, train Ours and the Motion baseline, "
        "score them on known and unknown locations, predict trajectories, and write "
        "OUT/report.html and OUT/report.md.",
    )
    parser.add_argument("--out", metavar="DIR", help="output folder (default demo_out)")
    parser.add_argument("--quick", action="store_true", default=None, help="~3 minute version")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--workers", type=int, help="processes for simulation and preprocessing")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from egonemo.demo import DemoConfig, run_demo, summary_lines

    cfg = resolve_config(DemoConfig, args, flags=("out", "quick", "seed", "workers"))
    result = run_demo(cfg)
    print()
    for line in summary_lines(result):
        print(line)
    print(f"\nreport: {result.report_html}  (and {result.report_md})")
    return 0
