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
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from egonemo.config import atomic_write_text
from egonemo.data.records import ScanRecord
from egonemo.errors import EgonemoError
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


@dataclass(frozen=True)
class EvaluateConfig:
    """Settings of ``egonemo evaluate``."""

    checkpoints: tuple[str, ...] = ()
    """Checkpoints to score (``best.ckpt`` of a run, or an exported ``.pt``)."""
    data: str = ""
    """A preprocess cache or a raw dataset (preprocessed into ``cache`` first)."""
    cache: str | None = None
    """Where a raw dataset's cache goes (default: the user cache folder)."""
    splits: tuple[str, ...] = ("test_known", "test_unknown")
    """Cache splits to score."""
    reference: bool = True
    """Also score the position-agnostic reference (one SWGMM fitted to all training motion)."""
    reference_max_samples: int = 20000
    """Training samples used to fit the reference (a random subset when there are more)."""
    heading_std_deg: float = 20.0
    """Heading std of the fixed-angular-variance NLL (the paper's 20°)."""
    floor_log_prob: float | None = None
    """Floor of log p per sample (NeMo-map uses log 1e-12 = -27.63); null: none (the default)."""
    device: str = "auto"
    """Device of the model: ``auto``, ``cpu``, ``cuda``..."""
    out: str | None = None
    """CSV file for the table (one row per method and split)."""
    seed: int = 0
    """Seed of the reference fit and its sample subset."""
    names: tuple[str, ...] = field(default_factory=tuple)
    """Method names for the checkpoints (default: the run folder's name)."""


def method_name(checkpoint: Path) -> str:
    """``runs/ours/checkpoints/best.ckpt`` → ``ours``; ``model.pt`` → ``model``."""
    if checkpoint.parent.name == "checkpoints":
        return checkpoint.parent.parent.name
    return checkpoint.stem


def evaluate(cfg: EvaluateConfig, progress: bool = True) -> list[SplitScore]:
    """Score every checkpoint (and the reference) on every split; returns SplitScore rows."""
    from egonemo.data.dataset import DatasetConfig, ScanRecordDataset
    from egonemo.datasets import ensure_cache
    from egonemo.model.estimator import MoDEstimator
    from egonemo.reference import ConstantField, fit_swgmm

    cache = ensure_cache(cfg.data, cfg.cache, progress=progress)
    std = math.radians(cfg.heading_std_deg)
    names = list(cfg.names) or [method_name(Path(c)) for c in cfg.checkpoints]
    if len(names) != len(cfg.checkpoints):
        raise EgonemoError("names: give one name per checkpoint")

    def records(split: str) -> list[ScanRecord]:
        ds = ScanRecordDataset(
            cache, DatasetConfig(splits=(split,), random_rotation=False, grid_sampling=False)
        )
        return [ds.record(i) for i in range(len(ds))]

    by_split: dict[str, list[ScanRecord]] = {}
    for split in cfg.splits:
        try:
            by_split[split] = records(split)
        except EgonemoError:
            by_split[split] = []
        if not by_split[split]:
            print(f"warning: split {split!r} has no scans in {cache}")
    rows: list[SplitScore] = []
    if cfg.reference:
        train = records("train")
        speed = np.concatenate([r.sample_speed_mps for r in train]) if train else np.zeros(0)
        heading = np.concatenate([r.sample_heading_rad for r in train]) if train else np.zeros(0)
        if len(speed) == 0:
            raise EgonemoError(f"{cache}: no training samples to fit the reference to")
        rng = np.random.default_rng(cfg.seed)
        if len(speed) > cfg.reference_max_samples:
            pick = rng.choice(len(speed), cfg.reference_max_samples, replace=False)
            speed, heading = speed[pick], heading[pick]
        reference = ConstantField(fit_swgmm(speed, heading, seed=cfg.seed))
        for split, recs in by_split.items():
            scores = score_scans(lambda r: reference, recs, std, cfg.floor_log_prob)
            rows.append(summarize("position-agnostic reference", split, scores))
    for name, ckpt in zip(names, cfg.checkpoints, strict=True):
        estimator = MoDEstimator.from_checkpoint(ckpt, device=cfg.device)

        def field_of(rec: ScanRecord, est: MoDEstimator = estimator) -> MoDField:
            return est.estimate(np.asarray(rec.points))

        for split, recs in by_split.items():
            scores = score_scans(field_of, recs, std, cfg.floor_log_prob)
            rows.append(summarize(name, split, scores))
    return rows
