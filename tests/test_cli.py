"""The CLI: commands listed, info, config flags, and the demo's real fit (a smoke test)."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

import pytest

from egonemo import cli


def test_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert re.search(rf"^\s+{name}\s", out, re.MULTILINE), name


def test_console_script_info() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "egonemo.cli", "info"], capture_output=True, text=True, check=True
    )
    import torch

    assert f"torch      {torch.__version__}" in result.stdout
    assert "cache dir" in result.stdout and "numba" in result.stdout


def test_python_dash_m_is_the_console_script() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "egonemo", "--version"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0 and re.match(r"egonemo \d", done.stdout)


def test_print_config_and_bad_override(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["demo", "--quick", "--set", "seed=5", "--print-config"])
    out = capsys.readouterr().out
    assert "# Seed of the world, the training and the stochastic baseline (not 0, the" in out
    assert "seed: 5" in out and "quick: true" in out
    assert cli.main(["demo", "--set", "sed=5"]) == 2
    assert "unknown key 'sed'" in capsys.readouterr().err


def test_cli_start_up_does_not_import_torch() -> None:
    code = (
        "import sys, egonemo.cli as c; c.build_parser(''); c.build_parser('info');"
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_public_api_resolves_lazily() -> None:
    import egonemo

    for name in egonemo.__all__:
        assert getattr(egonemo, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        egonemo.nope  # noqa: B018


def test_command_help_matches_the_table() -> None:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {action.dest: action.help for action in sub._choices_actions}
    assert helps == cli.COMMANDS
