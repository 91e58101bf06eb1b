"""The thread rule (egonemo.threads) by hand, and ``--threads`` on every command of the CLI."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Iterator

import pytest
import torch

from egonemo import cli, threads
from egonemo.threads import configure_threads, thread_rule, threads_from_environment


@pytest.mark.parametrize(
    ("cores", "load", "want"),
    [
        (2, 0.0, 2),  # quiet: both cores
        (2, 0.3, 2),  # 1.7 free cores round to 2
        (2, 0.5, 2),  # 1.5 rounds up
        (2, 0.51, 1),  # 1.49 rounds down
        (2, 1.0, 1),  # one busy process: the other core
        (2, 2.0, 1),  # both busy: no core free, still one thread
        (2, 6.3, 1),
        (1, 0.0, 1),
        (16, 3.2, 13),  # 12.8 free
        (16, 3.6, 12),  # 12.4 free
        (8, -1.0, 8),  # no load below 0
    ],
    ids=[
        "2-quiet",
        "2-light",
        "2-half",
        "2-just-over-half",
        "2-one-busy",
        "2-both-busy",
        "2-overloaded",
        "1-quiet",
        "16-rounds-up",
        "16-rounds-down",
        "8-negative-load",
    ],
)
def test_thread_rule_is_one_thread_per_free_core(cores: int, load: float, want: int) -> None:
    assert thread_rule(cores, load) == want


def test_thread_rule_needs_a_core() -> None:
    with pytest.raises(ValueError, match="cores must be at least 1"):
        thread_rule(0, 0.0)


@pytest.fixture
def restore_threads() -> Iterator[None]:
    """Torch's thread count as it was, after the test."""
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


@pytest.mark.usefixtures("restore_threads")
def test_configure_threads_sets_torch(monkeypatch: pytest.MonkeyPatch) -> None:
    assert configure_threads(2) == 2 and torch.get_num_threads() == 2
    monkeypatch.setattr(threads, "usable_cores", lambda: 2)
    monkeypatch.setattr(threads, "load_average", lambda: 1.2)
    assert configure_threads(None) == 1 and torch.get_num_threads() == 1
    with pytest.raises(ValueError, match="at least 1"):
        configure_threads(0)


def test_configure_threads_reaches_a_torch_imported_later() -> None:
    code = (
        "import os, sys; from egonemo.threads import configure_threads; configure_threads(1); "
        "print('torch' in sys.modules, os.environ['OMP_NUM_THREADS']); import torch; "
        "print(torch.get_num_threads())"
    )
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.split() == ["False", "1", "1"]


@pytest.mark.parametrize(
    ("value", "want"),
    [("3", 3), (" 2 ", 2), ("", None), ("0", None), ("2,1", None), ("many", None)],
    ids=["three", "spaces", "empty", "zero", "nested-list", "word"],
)
def test_threads_from_environment(monkeypatch: pytest.MonkeyPatch, value: str, want: int) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", value)
    assert threads_from_environment() == want


def test_threads_from_an_unset_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert threads_from_environment() is None


def _leaves(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> dict[str, list[str]]:
    """Every command's words → its option strings, found independently of cli's own walk."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return {" ".join(path): [s for a in parser._actions for s in a.option_strings]}
    out: dict[str, list[str]] = {}
    for action in subs:
        for name, child in action.choices.items():
            out.update(_leaves(child, (*path, name)))
    return out


def test_every_command_takes_threads() -> None:
    leaves = _leaves(cli.build_parser())
    assert {"info", "demo", "train", "plot lidar", "plot scene"} <= set(leaves)
    assert [words for words, options in leaves.items() if "--threads" not in options] == []


@pytest.mark.parametrize(
    "words",
    [
        ["info", "--threads", "3"],
        ["demo", "--threads", "3"],
        ["train", "--threads", "3"],
        ["estimate", "--threads", "3"],
        ["plot", "lidar", "--scan", "s.pcd", "--threads", "3"],
    ],
    ids=["info", "demo", "train", "estimate", "plot-leaf"],
)
def test_threads_is_parsed_on_a_command(words: list[str]) -> None:
    assert cli.build_parser(words[0]).parse_args(words).threads == 3


def test_threads_absent_is_absent() -> None:
    assert not hasattr(cli.build_parser("info").parse_args(["info"]), "threads")


@pytest.mark.parametrize("bad", ["0", "-1", "two"])
def test_threads_refuses_a_bad_count(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["info", "--threads", bad])
    assert exit_info.value.code == 2
    assert "expected a whole number of threads" in capsys.readouterr().err


@pytest.mark.usefixtures("restore_threads")
def test_main_applies_threads_before_the_command(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["info", "--threads", "2"]) == 0
    assert torch.get_num_threads() == 2
    assert "cpu (2 threads)" in capsys.readouterr().out  # as the command saw it
    assert cli.main(["info", "--threads", "1"]) == 0
    assert torch.get_num_threads() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "2")  # the default honours it...
    assert cli.main(["info"]) == 0 and torch.get_num_threads() == 2
    monkeypatch.delenv("OMP_NUM_THREADS")  # ...and is the rule without it
    monkeypatch.setattr(threads, "usable_cores", lambda: 2)
    monkeypatch.setattr(threads, "load_average", lambda: 0.1)
    assert cli.main(["info"]) == 0 and torch.get_num_threads() == 2
    monkeypatch.setattr(threads, "load_average", lambda: 1.9)
    assert cli.main(["info"]) == 0 and torch.get_num_threads() == 1
