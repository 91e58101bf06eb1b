"""``egonemo build-cliff``: a CLiFF-map of the tracked people of dataset sequences, as CSV.

The map is built in the sequences' world frame (see
:func:`egonemo.baselines.cliff_build.build_cliff_from_dataset`) and written in the MATLAB
CLiFF-map columns ``x, y, θ, ρ, c_θθ, c_θρ, c_ρθ, c_ρρ, w, motion_ratio, observation_ratio``
(angle-first covariance) with a header line; ``egonemo.load_cliff_map`` and CLiFF-LHMP read it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from egonemo.commands._common import add_config_arguments, resolve_config


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "build-cliff", help="build a CLiFF-map (CSV) from the tracks of dataset sequences"
    )
    parser.add_argument(
        "--data", required=True, metavar="D", help="dataset folder (JRDB layout, or synthetic)"
    )
    parser.add_argument(
        "--seq",
        required=True,
        nargs="+",
        metavar="S",
        help="sequences to take the tracks from (they must share one world frame)",
    )
    parser.add_argument("--out", required=True, metavar="FILE.csv", help="output CLiFF-map CSV")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from egonemo.baselines.cliff_build import (
        CliffBuildConfig,
        build_cliff_from_dataset,
        write_cliff_csv,
    )

    cfg = resolve_config(CliffBuildConfig, args)
    built = build_cliff_from_dataset(args.data, args.seq, cfg)
    out = Path(args.out)
    write_cliff_csv(out, built.rows)
    sequences = f"{len(args.seq)} sequence" + ("s" if len(args.seq) != 1 else "")
    print(
        f"wrote {out}: {len(built.locations_xy)} nodes, {built.num_components} components from "
        f"{built.num_moving} moving samples of {sequences} ({built.num_slow} slower than "
        f"{cfg.min_speed_mps:g} m/s left out)"
    )
    return 0
