"""The ``egonemo`` command line: one program, one subcommand per pipeline stage.

Each subcommand lives in ``egonemo.commands.<name>`` and exposes ``register(subparsers)``;
heavy imports (torch, numba) happen inside the command, so ``egonemo --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from egonemo.errors import EgonemoError

#: Subcommand modules under ``egonemo.commands``, in the order ``--help`` lists them.
COMMANDS = ("info", "simulate", "preprocess", "estimate", "predict", "plot", "demo")


def build_parser() -> argparse.ArgumentParser:
    from egonemo import __version__

    parser = argparse.ArgumentParser(
        prog="egonemo",
        description="Maps of pedestrian dynamics from one egocentric 3D LiDAR scan (EgoNeMo).",
    )
    parser.add_argument("--version", action="version", version=f"egonemo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"egonemo.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``egonemo`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.run(args)
    except EgonemoError as err:
        print(f"egonemo {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"egonemo {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
