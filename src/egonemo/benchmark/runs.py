"""The benchmark's training runs: one preset, input, seed and training set per run folder.

Every run trains in its own process (``python -m egonemo train --config RUN.yaml``): memory is
returned between runs (a long table in one process grew by ~2 GB a run) and a failed run names
itself. A run is reused when its folder holds ``COMPLETE`` and ``best.ckpt``, the resolved
experiment it was trained with equals the one asked for and its cache is the one it trained on
(``COMPLETE`` names the cache's manifest), so a killed benchmark continues where it stopped;
an unfinished or outdated run starts afresh.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from egonemo.benchmark.config import BenchmarkConfig
from egonemo.benchmark.store import manifest_id
from egonemo.config import load_config, save_config
from egonemo.demo import DEMO_MODEL
from egonemo.errors import EgonemoError
from egonemo.train.run import TrainConfig, resolve_train_config

#: Training sets of the reduced-data table, by name (``full``: the whole train split).
TRAINING_SETS = ("full", "fewer locations", "shorter durations")

#: Settings of ``--quick`` runs: a few steps each, enough to exercise every path.
QUICK_TRAINING = ("run.limit_scans=16", "experiment.optim.warmup_steps=2")


@dataclass(frozen=True)
class RunSpec:
    """One training run of the benchmark."""

    preset: str
    input: str
    seed: int
    training: str = "full"
    """One of :data:`TRAINING_SETS`."""

    @property
    def name(self) -> str:
        slug = {"full": "", "fewer locations": "-fewer-locations"}.get(self.training, "-shorter")
        return f"{self.preset}-{self.input}{slug}-s{self.seed}"


def run_config(
    spec: RunSpec, cfg: BenchmarkConfig, cache: Path, out: Path, train_sequences: tuple[str, ...]
) -> TrainConfig:
    """The resolved training config of a run."""
    network = DEMO_MODEL if cfg.network == "demo" else ()
    chosen = [f"experiment.data.train_sequences=[{', '.join(train_sequences)}]"]
    return resolve_train_config(
        spec.preset,
        spec.input,
        None,
        [
            *network,
            f"experiment.seed={spec.seed}",
            f"experiment.optim.epochs={1 if cfg.quick else cfg.epochs}",
            f"run.data={cache}",
            f"run.out={out / 'runs' / spec.name}",
            # "fewer locations" has no sequence to spare: a held-out one could be a place's
            # only one (its best.ckpt is then chosen by the training loss)
            f"run.val_sequences={_val_sequences(spec, cfg)}",
            "run.progress_bar=false",
            *(QUICK_TRAINING if cfg.quick else ()),
            *(chosen if train_sequences else ()),
            *cfg.train_overrides,
        ],
    )


def _val_sequences(spec: RunSpec, cfg: BenchmarkConfig) -> int:
    if spec.training == "fewer locations":
        return 0
    return 1 if cfg.quick else 2


def _same_data(complete: str, stamp: str) -> bool:
    """Whether a finished run trained on this cache (a COMPLETE written before runs named
    their cache says nothing: taken as this one)."""
    return complete.startswith(stamp) or not complete.startswith("data ")


def train_run(
    spec: RunSpec, cfg: BenchmarkConfig, cache: Path, out: Path, train_sequences: tuple[str, ...]
) -> Path:
    """Train one run (or reuse its finished folder); returns its ``best.ckpt``."""
    train_cfg = run_config(spec, cfg, cache, out, train_sequences)
    run_dir = Path(train_cfg.run.out)
    best = run_dir / "checkpoints" / "best.ckpt"
    record = out / "configs" / f"{spec.name}.yaml"
    record.parent.mkdir(parents=True, exist_ok=True)
    # Compared as configs, not as text: a setting added since (with its default) changes
    # nothing that was trained.
    old = load_config(TrainConfig, record) if record.is_file() else None
    # COMPLETE is written once training returned (a killed run has none) and names the
    # cache it trained on: a rebuilt cache retrains.
    complete = run_dir / "COMPLETE"
    stamp = f"data {manifest_id(cache)}\n"
    if (
        complete.is_file()
        and best.is_file()
        and old is not None
        and old.experiment == train_cfg.experiment
        and old.run.data == train_cfg.run.data
        and _same_data(complete.read_text(), stamp)
    ):
        return best
    save_config(train_cfg, record)
    if run_dir.exists():  # an unfinished or outdated run: start it afresh
        shutil.rmtree(run_dir)
    start = time.perf_counter()
    command = [sys.executable, "-m", "egonemo", "train", "--config", str(record)]
    print(f"training {spec.name}: {' '.join(command)}", flush=True)
    log = out / "logs" / f"{spec.name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("w") as handle:
        status = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT).returncode
    if status != 0 or not best.is_file():
        raise EgonemoError(f"training {spec.name} failed (exit {status}); its output is in {log}")
    seconds = time.perf_counter() - start
    complete.write_text(f"{stamp}trained in {seconds:.0f} s\n")
    print(f"trained {spec.name} in {seconds:.0f} s", flush=True)
    return best
