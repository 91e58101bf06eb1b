"""The report renders the same blocks to Markdown and to one self-contained HTML file."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from egonemo.report import Report


def test_report_markdown_and_html(tmp_path: Path) -> None:
    rep = Report("Demo <run>")
    rep.heading("Results")
    rep.paragraph("NLL of `ours` & the reference.")
    rep.table(["method", "NLL"], [["ours", "1.23"], ["reference", "2.00"]])
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    rep.figure(fig, "line", "a line")
    plt.close(fig)
    rep.code("egonemo demo --quick")
    md_path, html_path = rep.write(tmp_path)
    md = md_path.read_text()
    assert "| ours | 1.23 |" in md and "![a line](figures/line.png)" in md
    png = (tmp_path / "figures" / "line.png").read_bytes()
    assert png.startswith(b"\x89PNG")
    page = html_path.read_text()
    assert "<title>Demo &lt;run&gt;</title>" in page
    assert "<code>ours</code> &amp; the reference" in page
    assert "<td>1.23</td>" in page and "egonemo demo --quick" in page
    embedded = re.search(r'src="data:image/png;base64,([^"]+)"', page)
    assert embedded is not None and base64.b64decode(embedded.group(1)) == png
    assert 'src="figures' not in page  # nothing outside the file
