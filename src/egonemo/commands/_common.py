"""Plumbing shared by subcommands: config flags and printing the resolved config."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any, TypeVar

from egonemo.config import config_to_yaml, load_config

T = TypeVar("T")


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE``, ``--set KEY=VALUE`` and ``--print-config`` to a subcommand."""
    group = parser.add_argument_group("configuration")
    group.add_argument("--config", metavar="FILE", help="YAML file with settings to start from")
    group.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override one setting (dotted keys for sections); repeatable",
    )
    group.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved, commented config and exit",
    )


def resolve_config(
    cls: type[T], args: argparse.Namespace, flags: Sequence[str] = (), quiet: bool = False
) -> T:
    """Resolve a command's config and print it.

    Layers, later wins: the dataclass defaults, ``--config``, the command's own flags (named
    in ``flags``; each is a config key, applied when given), then ``--set`` overrides.
    """
    flag_overrides = []
    for key in flags:
        value = getattr(args, key.replace(".", "_"), None)
        if value is not None:
            flag_overrides.append(f"{key}={_yaml_scalar(value)}")
    cfg = load_config(cls, args.config, [*flag_overrides, *args.overrides])
    print_config(cfg, args, quiet=quiet)
    return cfg


def print_config(cfg: Any, args: argparse.Namespace, quiet: bool = False) -> None:
    """Print a resolved config (or, with ``--print-config``, its commented YAML and exit)."""
    if args.print_config:
        sys.stdout.write(config_to_yaml(cfg, comments=True))
        raise SystemExit(0)
    if not quiet:
        print(f"# resolved config ({args.command})")
        print(config_to_yaml(cfg).rstrip())
        print("# ---")


def _yaml_scalar(value: Any) -> str:
    import yaml

    return str(yaml.safe_dump(value, default_flow_style=True)).strip().removesuffix("...").strip()
