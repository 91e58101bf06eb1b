"""``egonemo evaluate``: the paper's NLLs of checkpoints and the reference on test splits."""

from __future__ import annotations

import argparse
from pathlib import Path

from egonemo.commands._common import add_config_arguments, add_rotations_argument, resolve_config


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("evaluate", help="the paper's NLLs of checkpoints on test splits")
    parser.add_argument(
        "--checkpoint",
        dest="checkpoints",
        action="append",
        metavar="CKPT",
        help="a checkpoint to score (repeatable), or pretrained:NAME; without any, the "
        "pretrained egonemo-synth",
    )
    parser.add_argument("--data", metavar="DIR")
    parser.add_argument("--split", dest="splits", nargs="+", metavar="SPLIT")
    parser.add_argument("--out", metavar="CSV")
    add_rotations_argument(parser, default=None)
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from egonemo.evaluate import (
        EvaluateConfig,
        evaluate,
        format_sense_table,
        format_table,
        write_csv,
    )

    cfg = resolve_config(
        EvaluateConfig,
        args,
        flags=("checkpoints", "data", "splits", "out", "rotations"),
    )
    if not cfg.checkpoints:
        from dataclasses import replace

        from egonemo.pretrained import DEFAULT, PREFIX, checkpoint_label

        print(f"using {checkpoint_label(None)}")
        cfg = replace(cfg, checkpoints=(PREFIX + DEFAULT,))
    rows = evaluate(cfg)
    print(format_table(rows))
    print()
    print("Sense and calibration of moving samples (egonemo plot reliability CSV draws it):")
    print(format_sense_table(rows))
    if cfg.out:
        write_csv(Path(cfg.out), rows)
        print(f"wrote {cfg.out}")
    return 0
