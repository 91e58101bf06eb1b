"""Scoring maps of dynamics on held-out scans with the paper's NLLs.

For every scan of a split, its field (estimated from that scan alone, or any other MoDField)
scores the motion samples recorded around it: both cell-averaged NLLs of
:func:`egonemo.model.evaluation.paper_nll` over the central 10 m × 10 m. A split's score is the
mean over its scans (each scan one deployment); the spread over scans is reported beside it.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from egonemo.config import atomic_write_text
from egonemo.data.records import ScanRecord
from egonemo.field import MoDField
from egonemo.model.evaluation import paper_nll


class ScanScore(NamedTuple):
    """Both NLLs of one scan."""

    sequence: str
    frame_id: int
    nll: float
    nll_fixed_heading: float
    num_samples: int


class SplitScore(NamedTuple):
    """A method's score on one split."""

    method: str
    split: str
    nll: float
    """Mean over scans of the cell-averaged NLL (nats)."""
    nll_std: float
    """Standard deviation over scans."""
    nll_fixed_heading: float
    """The same with heading std fixed at 20° and no correlation."""
    nll_fixed_heading_std: float
    num_scans: int
    num_samples: int


def score_scans(
    field_of: Callable[[ScanRecord], MoDField],
    records: Iterable[ScanRecord],
    heading_std_rad: float = math.radians(20.0),
    floor_log_prob: float | None = None,
) -> list[ScanScore]:
    """Both NLLs of every record that has samples in the central region."""
    scores = []
    for rec in records:
        if len(rec.sample_xy) == 0:
            continue
        result = paper_nll(
            field_of(rec),
            rec.sample_xy,
            rec.sample_speed_mps,
            rec.sample_heading_rad,
            heading_std_rad=heading_std_rad,
            floor_log_prob=floor_log_prob,
        )
        if result.nll.num_samples == 0:
            continue
        scores.append(
            ScanScore(
                rec.sequence,
                rec.frame_id,
                result.nll.value,
                result.nll_fixed_heading.value,
                result.nll.num_samples,
            )
        )
    return scores


def summarize(method: str, split: str, scores: list[ScanScore]) -> SplitScore:
    """Mean and spread over scans."""
    nll = np.array([s.nll for s in scores])
    fixed = np.array([s.nll_fixed_heading for s in scores])

    def mean(a: np.ndarray) -> float:
        return float(a.mean()) if len(a) else math.nan

    def std(a: np.ndarray) -> float:
        return float(a.std()) if len(a) else math.nan

    return SplitScore(
        method,
        split,
        mean(nll),
        std(nll),
        mean(fixed),
        std(fixed),
        len(scores),
        int(sum(s.num_samples for s in scores)),
    )


def format_table(rows: list[SplitScore]) -> str:
    """A Markdown table: one row per method, NLL and 20°-variance NLL per split."""
    splits = list(dict.fromkeys(r.split for r in rows))
    methods = list(dict.fromkeys(r.method for r in rows))
    by_key = {(r.method, r.split): r for r in rows}
    head = "| method | " + " | ".join(f"{s} NLL | {s} (20° var)" for s in splits) + " |"
    rule = "|---|" + "---|---|" * len(splits)
    lines = [head, rule]
    for m in methods:
        cells = []
        for s in splits:
            r = by_key.get((m, s))
            if r is None:
                cells += ["", ""]
            else:
                cells += [
                    f"{r.nll:.2f} ({r.nll_std:.2f})",
                    f"{r.nll_fixed_heading:.2f} ({r.nll_fixed_heading_std:.2f})",
                ]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csv(path: Path, rows: list[SplitScore]) -> None:
    """One row per (method, split), written atomically."""
    import io

    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(SplitScore._fields)
    for r in rows:
        writer.writerow(r)
    atomic_write_text(path, buffer.getvalue())
