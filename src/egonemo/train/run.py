"""A training run: config, data, Lightning trainer, checkpoints and logs in one folder.

The run folder holds ``config.yaml`` (the resolved :class:`TrainConfig`), ``checkpoints/``
(``best.ckpt`` by the validation cell NLL of moving samples, ``last.ckpt``, both written
atomically; either loads with :meth:`egonemo.MoDEstimator.from_checkpoint`), ``logs/`` (CSV
and TensorBoard) and, when ``data`` is a raw dataset, ``cache/`` (its preprocessed scan
records). Multi-GPU and multi-node training is Lightning's DDP (``devices``, ``strategy``,
``num_nodes``).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO

from egonemo.config import atomic_write_bytes, load_config, save_config
from egonemo.datasets import ensure_cache
from egonemo.errors import EgonemoError
from egonemo.model.presets import EgoNeMoConfig, preset


@dataclass(frozen=True)
class RunConfig:
    """Where a run reads and writes, and how Lightning runs it."""

    data: str = ""
    """A raw dataset folder (JRDB layout, e.g. written by ``egonemo simulate``) or a cache
    written by ``egonemo preprocess``."""
    out: str = "runs/egonemo"
    """The run folder (checkpoints/, logs/, config.yaml, cache/ for raw data)."""
    max_epochs: int | None = None
    """Stop after this many epochs (default: the experiment's ``optim.epochs``)."""
    limit_scans: int | None = None
    """Train on at most this many scans (for small runs)."""
    val_sequences: int = 5
    """Training sequences held out for the per-epoch sanity NLL (the paper keeps 5)."""
    workers: int = 0
    """DataLoader worker processes (0: load in the training process)."""
    preprocess_workers: int = 1
    """Processes for preprocessing a raw dataset."""
    accelerator: str = "auto"
    """Lightning accelerator: ``auto``, ``cpu``, ``gpu``..."""
    devices: int | str = "auto"
    """Lightning devices: ``auto``, a count (``4``) or a list of indices (``0,1``)."""
    strategy: str = "auto"
    """Lightning strategy: ``auto``, ``ddp``..."""
    num_nodes: int = 1
    """Machines for multi-node DDP."""
    checkpoint_every_n_steps: int = 50
    """Also refresh ``last.ckpt`` every n optimiser steps, so a kill loses at most these."""
    progress_bar: bool = True
    """Show Lightning's progress bar."""


@dataclass(frozen=True)
class TrainConfig:
    """Settings of ``egonemo train``: the experiment (what is learnt) and the run (where, how)."""

    experiment: EgoNeMoConfig = field(default_factory=EgoNeMoConfig)
    """The model, losses, optimiser and data settings (a preset, then overrides)."""
    run: RunConfig = field(default_factory=RunConfig)
    """Data, output folder and Lightning settings."""


class RunResult(NamedTuple):
    best_checkpoint: Path | None
    last_checkpoint: Path
    best_val_nll: float | None
    """The best validation cell NLL over moving samples (what ``best.ckpt`` was chosen by)."""
    epochs: int
    steps: int


def resolve_train_config(
    preset_name: str,
    input_kind: str,
    config_file: str | None,
    overrides: list[str],
) -> TrainConfig:
    """Preset → ``--config`` file → overrides, resolved into a :class:`TrainConfig`."""
    base = TrainConfig(experiment=preset(preset_name, input=input_kind))  # type: ignore[arg-type]
    return load_config(TrainConfig, config_file, overrides, base=base)


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint IO that writes through a temporary file and a rename."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: str | os.PathLike[str], storage_options: Any = None
    ) -> None:
        buffer = io.BytesIO()
        torch.save(checkpoint, buffer)
        atomic_write_bytes(Path(path), buffer.getvalue())


def train(cfg: TrainConfig, resume: bool = False) -> RunResult:
    """Run (or resume) training; returns where the checkpoints are and the best validation NLL."""
    import lightning.pytorch as pl
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

    from egonemo.train.data import build_loaders
    from egonemo.train.module import VAL_MOVING_NLL, EgoNeMoModule

    out = Path(cfg.run.out)
    ckpt_dir = out / "checkpoints"
    last = ckpt_dir / "last.ckpt"
    if resume and not last.is_file():
        raise EgonemoError(f"--resume: {last} does not exist; start the run without --resume")
    if not resume and last.is_file():
        raise EgonemoError(
            f"{out} already holds a run ({last}); pass --resume to continue it or choose "
            "another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    save_config(cfg, out / "config.yaml")
    cache = ensure_cache(
        cfg.run.data,
        out / "cache",
        scan_every=cfg.experiment.data.frame_stride,
        workers=cfg.run.preprocess_workers,
        progress=cfg.run.progress_bar,
    )
    exp = cfg.experiment
    loaders = build_loaders(
        cache,
        exp,
        num_val_sequences=cfg.run.val_sequences,
        limit_scans=cfg.run.limit_scans,
        workers=cfg.run.workers,
    )
    print(
        f"training on {len(loaders.train.dataset)} scans of {len(loaders.train_sequences)} "  # type: ignore[arg-type]
        f"sequences; sanity check on {', '.join(loaders.val_sequences) or 'none'}"
    )
    pl.seed_everything(exp.seed, workers=True, verbose=False)
    module = EgoNeMoModule(exp, seed=exp.seed, data_manifest_hash=loaders.manifest_hash)
    monitor = VAL_MOVING_NLL if loaders.val is not None else "train/loss"
    best = ModelCheckpoint(
        dirpath=ckpt_dir,
        filename="best",
        monitor=monitor,
        mode="min",
        save_top_k=1,
        save_last=False,
        enable_version_counter=False,
    )
    periodic = ModelCheckpoint(
        dirpath=ckpt_dir,
        filename="last",
        every_n_train_steps=cfg.run.checkpoint_every_n_steps,
        save_on_train_epoch_end=True,
        save_top_k=1,
        enable_version_counter=False,
    )
    callbacks: list[Any] = [best, periodic]
    if exp.optim.ema_decay > 0:
        from lightning.pytorch.callbacks import WeightAveraging
        from torch.optim.swa_utils import get_ema_multi_avg_fn

        # Validation and the checkpoints it writes see the averaged weights.
        ema = get_ema_multi_avg_fn(exp.optim.ema_decay)  # type: ignore[no-untyped-call]
        callbacks.append(WeightAveraging(multi_avg_fn=ema))
    devices: Any = cfg.run.devices
    if isinstance(devices, str) and devices != "auto":
        try:
            devices = [int(d) for d in devices.split(",") if d.strip()]
        except ValueError:
            raise EgonemoError(
                f"run.devices={devices!r}: expected auto, a count or 0,1,..."
            ) from None
    trainer = pl.Trainer(
        max_epochs=cfg.run.max_epochs or exp.optim.epochs,
        accelerator=cfg.run.accelerator,
        devices=devices,
        strategy=cfg.run.strategy,
        num_nodes=cfg.run.num_nodes,
        default_root_dir=out,
        logger=[
            # A new version folder per (re)start, so resuming never overwrites earlier logs.
            CSVLogger(out / "logs", name="csv"),
            TensorBoardLogger(out / "logs", name="tensorboard", default_hp_metric=False),
        ],
        callbacks=callbacks,
        plugins=[AtomicCheckpointIO()],
        enable_progress_bar=cfg.run.progress_bar,
        log_every_n_steps=1,
        deterministic=False,
    )
    trainer.fit(
        module,
        train_dataloaders=loaders.train,
        val_dataloaders=loaders.val,
        ckpt_path=str(last) if resume else None,
    )
    best_score = best.best_model_score
    return RunResult(
        best_checkpoint=Path(best.best_model_path) if best.best_model_path else None,
        last_checkpoint=last,
        best_val_nll=None if best_score is None or monitor != VAL_MOVING_NLL else float(best_score),
        epochs=trainer.current_epoch,
        steps=trainer.global_step,
    )
