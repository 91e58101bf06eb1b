"""The CLI: commands listed, info, config flags, and the demo's real fit (a smoke test)."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

import pytest

from egonemo import cli
from egonemo.commands.demo import DemoConfig
from egonemo.config import field_docs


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


def test_print_config_and_bad_override(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["demo", "--set", "steps=5", "--print-config"])
    out = capsys.readouterr().out
    assert "# Adam steps of the fit." in out and "steps: 5" in out
    assert cli.main(["demo", "--set", "stepz=5"]) == 2
    assert "unknown key 'stepz'" in capsys.readouterr().err


def test_every_demo_field_is_documented() -> None:
    docs = field_docs(DemoConfig)
    assert docs and all(docs.values())


def test_smoke_demo_fit_beats_the_reference(capsys: pytest.CaptureFixture[str]) -> None:
    status = cli.main(["demo", "--set", "num_samples=1500", "--set", "steps=250"])
    out = capsys.readouterr().out
    assert status == 0, out
    nll = {
        m.group(1).strip(): float(m.group(2))
        for m in re.finditer(r"^\s+(\D+?)\s+(-?\d+\.\d+)$", out, re.M)
    }
    # Held-out NLL of the fit is within 0.05 nats of the true mixture's.
    assert nll["fitted SWGMM"] < nll["true mixture"] + 0.05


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
