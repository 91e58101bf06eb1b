"""``egonemo evaluate``: the paper's NLLs of checkpoints and the reference on test splits."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from egonemo.commands._common import add_config_arguments, resolve_config

if TYPE_CHECKING:
    from egonemo.data.records import ScanRecord
    from egonemo.evaluate import SplitScore
    from egonemo.field import MoDField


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


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("evaluate", help="the paper's NLLs of checkpoints on test splits")
    parser.add_argument("--checkpoint", dest="checkpoints", action="append", metavar="CKPT")
    parser.add_argument("--data", metavar="DIR")
    parser.add_argument("--split", dest="splits", nargs="+", metavar="SPLIT")
    parser.add_argument("--out", metavar="CSV")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def method_name(checkpoint: Path) -> str:
    """``runs/ours/checkpoints/best.ckpt`` → ``ours``; ``model.pt`` → ``model``."""
    if checkpoint.parent.name == "checkpoints":
        return checkpoint.parent.parent.name
    return checkpoint.stem


def evaluate(cfg: EvaluateConfig, progress: bool = True) -> list[SplitScore]:
    """Score every checkpoint (and the reference) on every split; returns SplitScore rows."""
    import math

    import numpy as np

    from egonemo.data.dataset import DatasetConfig, ScanRecordDataset
    from egonemo.datasets import ensure_cache
    from egonemo.errors import EgonemoError
    from egonemo.evaluate import score_scans, summarize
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


def run(args: argparse.Namespace) -> int:
    from egonemo.evaluate import format_table, write_csv

    cfg = resolve_config(
        EvaluateConfig,
        args,
        flags=("checkpoints", "data", "splits", "out"),
    )
    rows = evaluate(cfg)
    print(format_table(rows))
    if cfg.out:
        write_csv(Path(cfg.out), rows)
        print(f"wrote {cfg.out}")
    return 0
