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


CHECKPOINT_HELP = (
    "trained checkpoint, or pretrained:NAME for a packaged model (default: the pretrained "
    "egonemo-synth, docs/pretrained.md)"
)


def add_checkpoint_argument(parser: argparse.ArgumentParser) -> None:
    """``--checkpoint C``, optional: without it the packaged pretrained model is used."""
    parser.add_argument("--checkpoint", metavar="C", help=CHECKPOINT_HELP)


ROTATIONS_HELP = (
    "read each scan under N turns about the sensor and average the maps (a test-time ensemble, "
    "N times the encoder's cost; docs/model.md, 'Test-time rotations'; default 1, the paper's "
    "single reading)"
)


def add_rotations_argument(parser: argparse.ArgumentParser, default: int | None = 1) -> None:
    """``--rotations N``: the estimator's test-time turns of each scan."""
    parser.add_argument("--rotations", type=int, metavar="N", default=default, help=ROTATIONS_HELP)


def load_estimator(checkpoint: str | None, device: str, rotations: int = 1) -> Any:
    """The :class:`MoDEstimator` of a ``--checkpoint`` argument (saying so when it is the
    packaged default), reading each scan under ``rotations`` turns."""
    from egonemo.model.estimator import MoDEstimator
    from egonemo.pretrained import checkpoint_label, resolve_checkpoint

    if checkpoint is None:
        print(f"using {checkpoint_label(None)}")
    return MoDEstimator.from_checkpoint(
        resolve_checkpoint(checkpoint), device=device, rotations=rotations
    )


def add_scan_arguments(source: Any, parser: argparse.ArgumentParser) -> None:
    """``--scan FILE`` (in the mutually exclusive ``source`` group) and the sensor's pose."""
    source.add_argument(
        "--scan",
        metavar="FILE",
        help="one scan: .pcd, .npy (N x 3|4) or KITTI .bin (float32 x y z i), in the base "
        "frame unless --base-height or --base-transform says where the sensor is",
    )
    pose = parser.add_mutually_exclusive_group()
    pose.add_argument(
        "--base-height",
        type=float,
        metavar="H",
        help="the --scan is in a level sensor's frame (x forward, z up), its origin H metres "
        "above the floor",
    )
    pose.add_argument(
        "--base-transform",
        metavar="M",
        help="the --scan's 4x4 base_T_sensor: a file (.npy or 16 numbers) or 16 numbers "
        "'r00,r01,...', row by row, in the base frame of JRDB's robot (floor 0.74 m below)",
    )


def scan_from_args(args: argparse.Namespace) -> tuple[Any, str]:
    """The ``(N, 4)`` base-frame points of ``--scan`` (or ``--data/--seq/--frame``) and a
    description of where they came from."""
    from egonemo.errors import EgonemoError

    if args.data is not None:
        from egonemo.datasets import scan_of_frame

        if args.seq is None or args.frame is None:
            raise EgonemoError("--data needs --seq S and --frame F (a frame with a point cloud)")
        if getattr(args, "base_height", None) is not None or getattr(args, "base_transform", None):
            raise EgonemoError(
                "--base-height/--base-transform apply to --scan; a dataset's calibration "
                "already places its points"
            )
        seq, index = scan_of_frame(args.data, args.seq, args.frame)
        return seq.scan(index), f"frame {args.frame} of sequence {args.seq}"
    from egonemo.data.user_scan import read_scan

    points = read_scan(
        args.scan, base_height=args.base_height, base_transform=args.base_transform or None
    )
    return points, f"scan {args.scan}"
