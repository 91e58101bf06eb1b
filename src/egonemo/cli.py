"""The ``egonemo`` command line: one program, one subcommand per pipeline stage.

Each subcommand lives in ``egonemo.commands.<name>`` and exposes ``register(subparsers)``;
heavy imports (torch, numba) happen inside the command, so ``egonemo --help`` stays fast. Every
command, down to the leaves of ``egonemo plot``, also takes ``--threads N``: torch's intra-op
threads, applied before the command runs (:mod:`egonemo.threads`).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
import warnings
from collections.abc import Iterator, Sequence
from typing import TextIO

from egonemo.errors import EgonemoError

#: Subcommands: name → one-line help, in the order of ``--help``; a command's module under
#: ``egonemo.commands`` is its name with ``_`` for ``-``.
#: Only the invoked command's module is imported, so ``egonemo --help`` stays fast.
COMMANDS = {
    "info": "show versions, devices and data/cache folders",
    "simulate": "write a synthetic dataset (layouts, crowds, LiDAR) in JRDB format",
    "preprocess": "turn JRDB/SiT sequences into cached training records",
    "train": "train a model (a preset of the paper) with Lightning",
    "evaluate": "the paper's NLLs of checkpoints on test splits",
    "estimate": "predict the map of dynamics of one LiDAR scan",
    "predict": "predict trajectories on a map of dynamics and report ADE/FDE",
    "plot": "draw pictures of datasets and results",
    "demo": "run the main job end to end and report what it did",
    "export": "export a checkpoint as ONNX graphs",
    "build-cliff": "build a CLiFF-map (CSV) from the tracks of dataset sequences",
    "benchmark": "the paper's tables: EgoNeMo against NeMo-map, CLiFF-map and BFF",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI parser; only ``command``'s module is imported (all of them when None)."""
    from egonemo import __version__

    parser = argparse.ArgumentParser(
        prog="egonemo",
        description="Maps of pedestrian dynamics from one egocentric 3D LiDAR scan (EgoNeMo).",
    )
    parser.add_argument("--version", action="version", version=f"egonemo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        if command is None or name == command:
            module = name.replace("-", "_")
            importlib.import_module(f"egonemo.commands.{module}").register(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    for leaf in {id(p): p for p in _leaf_parsers(parser)}.values():  # once per alias
        add_threads_argument(leaf)
    return parser


def add_threads_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--threads N`` (torch's intra-op threads) to a command."""
    parser.add_argument(
        "--threads",
        type=_positive_int,
        # Absent stays absent, so a command's own default never hides the rule's.
        default=argparse.SUPPRESS,
        metavar="N",
        help="torch's intra-op threads (default: $OMP_NUM_THREADS if set, else one per free "
        "core from the load average, at least 1; egonemo.threads)",
    )


def _leaf_parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """The parsers under ``parser`` that run a command: those without subcommands of their own
    (``egonemo info``, ``egonemo plot lidar``); ``parser`` itself if it has none."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [parser]
    return [leaf for a in subs for child in a.choices.values() for leaf in _leaf_parsers(child)]


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of threads ≥ 1, got {text!r}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``egonemo`` console script; returns the exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    command = next((w for w in words if not w.startswith("-")), "")
    parser = build_parser(command if command in COMMANDS else "")
    args = parser.parse_args(words)
    from egonemo.threads import configure_threads, threads_from_environment

    configure_threads(getattr(args, "threads", None) or threads_from_environment())
    try:
        with _warnings_as_messages(f"egonemo {args.command}"):
            status = args.run(args)
    except EgonemoError as err:
        print(f"egonemo {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"egonemo {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


@contextlib.contextmanager
def _warnings_as_messages(prefix: str) -> Iterator[None]:
    """egonemo's own warnings about the user's input (a scan's frame, dropped points) as one
    line ``PREFIX: warning: ...`` on stderr, like its errors, instead of Python's
    ``file:line: Category: ...`` with a line of egonemo's source; other warnings as usual."""
    from egonemo.data.scan_checks import ScanWarning

    default = warnings.showwarning

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        if issubclass(category, ScanWarning):
            print(f"{prefix}: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = default


if __name__ == "__main__":
    sys.exit(main())
