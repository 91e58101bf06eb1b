"""The main job end to end: ``egonemo demo --quick`` (about 1.5 minutes on 2 cores)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from egonemo import cli
from egonemo.config import field_docs
from egonemo.demo import DemoConfig


def test_every_demo_setting_is_documented() -> None:
    docs = field_docs(DemoConfig)
    assert docs and all(docs.values())


@pytest.mark.slow
def test_quick_demo_beats_the_reference_on_unknown_locations(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    assert cli.main(["demo", "--quick", "--out", str(out), "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    md = (out / "report.md").read_text()
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page and "<table>" in page
    assert len(list((out / "figures").glob("unknown-*.png"))) >= 3  # three unknown locations
    # NLL table: method, then NLL and 20°-var NLL for test_known and test_unknown.
    rows = {}
    for line in md.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 5 and cells[0] in ("position-agnostic reference", "ours", "motion"):
            rows[cells[0]] = [float(re.match(r"-?\d+\.\d+", c).group()) for c in cells[1:]]  # type: ignore[union-attr]
    assert set(rows) == {"position-agnostic reference", "ours", "motion"}
    assert all(math.isfinite(v) for values in rows.values() for v in values)
    unknown_nll = 2
    assert rows["ours"][unknown_nll] < rows["position-agnostic reference"][unknown_nll]
    # ADE/FDE table has the three predictors with finite numbers.
    for method in ("hmp", "cliff-lhmp", "cvm"):
        line = next(x for x in md.splitlines() if x.startswith(f"| {method} |"))
        assert all(math.isfinite(float(c)) for c in line.strip("|").split("|")[1:])
    assert "report:" in printed and "test_unknown" in printed
    assert "egonemo train --config" in md
