"""A training run: config, data, Lightning trainer, checkpoints and logs in one folder.

The run folder holds ``config.yaml`` (the resolved :class:`TrainConfig`), ``checkpoints/``
(``best.ckpt`` by the validation cell NLL of moving samples, ``last.ckpt`` refreshed every
``run.checkpoint_every_n_steps`` steps, after each epoch and at the end, with the one it
replaced kept as ``last.prev.ckpt``; all written atomically, each loads with
:meth:`egonemo.MoDEstimator.from_checkpoint`), ``logs/`` (CSV and TensorBoard, a new version
per start) and, when ``data`` is a raw dataset, ``cache/`` (its preprocessed scan records).
Multi-GPU and multi-node training is Lightning's DDP (``devices``, ``strategy``,
``num_nodes``).

Resuming (:func:`resolve_resume_config`, ``train(..., resume=True)``) continues the run with
its own ``config.yaml``: only the settings in :data:`RESUMABLE` may change, and everything is
checked (the config, the checkpoint, the data) before anything in the folder is written.
"""

from __future__ import annotations

import dataclasses
import io
import os
import sys
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import lightning.pytorch as pl
import torch
from lightning.pytorch.callbacks import Callback, ModelCheckpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO

from egonemo.config import (
    ConfigError,
    atomic_write_bytes,
    check_number,
    config_to_dict,
    differing_keys,
    load_config,
    lookup_dotted,
    save_config,
)
from egonemo.datasets import ensure_cache
from egonemo.errors import EgonemoError
from egonemo.model.presets import EgoNeMoConfig, ModelConfig, preset
from egonemo.provenance import cache_world, place_keys

if TYPE_CHECKING:
    from egonemo.train.module import EgoNeMoModule

CONFIG_NAME = "config.yaml"
LAST_NAME = "last.ckpt"
PREVIOUS_NAME = "last.prev.ckpt"
"""``last.ckpt`` before its latest refresh: what ``--resume`` falls back to."""


@dataclass(frozen=True)
class RunConfig:
    """Where a run reads and writes, and how Lightning runs it."""

    data: str = ""
    """A raw dataset folder (JRDB layout, e.g. written by ``egonemo simulate``) or a cache
    written by ``egonemo preprocess``."""
    out: str = "runs/egonemo"
    """The run folder (checkpoints/, logs/, config.yaml, cache/ for raw data)."""
    init_from: str = ""
    """Start from the network weights of this checkpoint (a file that
    :meth:`egonemo.MoDEstimator.from_checkpoint` reads, or ``pretrained:NAME``) instead of a
    fresh initialisation: fine-tuning. Its network settings (``experiment.model``, precision
    and canonical frame aside) must be the run's; the optimiser, the schedule and the step
    count start afresh. Empty: train from scratch."""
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
    """Lightning devices: ``auto``, a count (``4``; ``-1``: all) or a list of indices
    (``0,1``)."""
    strategy: str = "auto"
    """Lightning strategy: ``auto``, ``ddp``..."""
    num_nodes: int = 1
    """Machines for multi-node DDP."""
    checkpoint_every_n_steps: int = 50
    """Also refresh ``last.ckpt`` every n optimiser steps, so a kill loses at most these (0:
    only after each epoch and at the end)."""
    progress_bar: bool = True
    """Show Lightning's progress bar."""

    def __post_init__(self) -> None:
        if not self.out:
            raise ConfigError("run.out='': expected a run folder")
        if self.max_epochs is not None:
            check_number("run.max_epochs", self.max_epochs, at_least=1)
        if self.limit_scans is not None:
            check_number("run.limit_scans", self.limit_scans, at_least=1)
        check_number("run.val_sequences", self.val_sequences, at_least=0)
        check_number("run.workers", self.workers, at_least=0)
        check_number("run.preprocess_workers", self.preprocess_workers, at_least=1)
        self.lightning_devices()
        check_number("run.num_nodes", self.num_nodes, at_least=1)
        check_number("run.checkpoint_every_n_steps", self.checkpoint_every_n_steps, at_least=0)

    def lightning_devices(self) -> int | str | list[int]:
        """``devices`` as Lightning takes it (``"0,1"`` → ``[0, 1]``)."""
        expected = "expected auto, a count >= 1, -1 (all) or indices 0,1,..."
        if isinstance(self.devices, int):
            if self.devices < 1 and self.devices != -1:
                raise ConfigError(f"run.devices={self.devices}: {expected}")
            return self.devices
        if self.devices == "auto":
            return "auto"
        try:
            indices = [int(d) for d in self.devices.split(",") if d.strip()]
        except ValueError:
            indices = []
        if not indices or min(indices) < 0:
            raise ConfigError(f"run.devices={self.devices!r}: {expected}")
        return indices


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


#: The settings a resumed run may change: how long, and on what hardware. All else (the
#: experiment, the data, the held-out sequences) is what its checkpoint was trained with.
#: ``run.out`` is the folder being resumed, wherever it is now.
RESUMABLE = frozenset(
    {
        "run.out",
        "run.max_epochs",
        "run.workers",
        "run.preprocess_workers",
        "run.accelerator",
        "run.devices",
        "run.strategy",
        "run.num_nodes",
        "run.checkpoint_every_n_steps",
        "run.progress_bar",
    }
)


def resolve_train_config(
    preset_name: str,
    input_kind: str,
    config_file: str | None,
    overrides: list[str],
) -> TrainConfig:
    """Preset → ``--config`` file → overrides, resolved into a :class:`TrainConfig`."""
    base = TrainConfig(experiment=preset(preset_name, input=input_kind))  # type: ignore[arg-type]
    return load_config(TrainConfig, config_file, overrides, base=base)


def resolve_resume_config(
    out: str | os.PathLike[str],
    preset_name: str | None,
    input_kind: str | None,
    config_file: str | None,
    overrides: list[str],
) -> TrainConfig:
    """The settings of ``--resume``: ``out/config.yaml``, then ``--config`` and overrides.

    ``preset_name`` and ``input_kind`` are the ``--preset`` and ``--input`` given (None: not
    given). A setting given that differs from the saved one is an error naming each such key,
    unless it is one of :data:`RESUMABLE`. Reads only.
    """
    saved = read_run_config(out)
    problems = []
    if preset_name is not None:
        preset(preset_name)  # an unknown name is an error that lists the known ones
        if preset_name != saved.experiment.name:
            problems.append(_change("--preset", saved.experiment.name, preset_name))
    if input_kind is not None and input_kind != saved.experiment.model.input:
        problems.append(_change("--input", saved.experiment.model.input, input_kind))
    base = dataclasses.replace(saved, run=dataclasses.replace(saved.run, out=str(out)))
    given = load_config(TrainConfig, config_file, overrides, base=base)
    problems += resume_conflicts(saved, given)
    if not _same_path(given.run.out, str(out)):
        problems.append(f"run.out: --resume continues {out}, the settings name {given.run.out}")
    if problems:
        raise EgonemoError(_refusal(Path(out) / CONFIG_NAME, problems))
    return given


def read_run_config(out: str | os.PathLike[str]) -> TrainConfig:
    """The :class:`TrainConfig` a run folder was started with (its ``config.yaml``)."""
    path = Path(out) / CONFIG_NAME
    if not path.is_file():
        raise EgonemoError(
            f"--resume: {path} does not exist, so {out} holds no run to continue; start it "
            "without --resume"
        )
    return load_config(TrainConfig, path)


def resume_conflicts(saved: TrainConfig, given: TrainConfig) -> list[str]:
    """The settings of ``given`` that differ from a run's ``saved`` ones and may not on resume,
    each as ``key: saved → given``."""
    old, new = config_to_dict(saved), config_to_dict(given)
    problems = []
    for key in differing_keys(old, new):
        if key in RESUMABLE or (key == "run.data" and _same_path(saved.run.data, given.run.data)):
            continue
        problems.append(_change(key, lookup_dotted(old, key), lookup_dotted(new, key)))
    return problems


def _change(
    key: str, saved: Any, given: Any, where: tuple[str, str] = ("in the run", "given")
) -> str:
    return f"{key}: {saved!r} {where[0]}, {given!r} {where[1]}"


def _refusal(config_path: Path, problems: Sequence[str]) -> str:
    allowed = ", ".join(sorted(k for k in RESUMABLE if k != "run.out"))
    return (
        f"--resume continues the run with its own settings ({config_path}); these differ:\n  "
        + "\n  ".join(problems)
        + f"\nleave them out to resume (only {allowed} may change), or start a new run "
        "in another --out"
    )


def _same_path(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint IO that writes through a temporary file and a rename.

    A file named in ``keep_previous`` is not lost when it is replaced: it becomes
    ``<stem>.prev.ckpt`` (``last.ckpt`` → ``last.prev.ckpt``) first.
    """

    def __init__(self, keep_previous: Collection[str] = (LAST_NAME,)) -> None:
        super().__init__()
        self.keep_previous = frozenset(keep_previous)

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: str | os.PathLike[str], storage_options: Any = None
    ) -> None:
        target = Path(path)
        buffer = io.BytesIO()
        torch.save(checkpoint, buffer)
        if target.name in self.keep_previous and target.is_file():
            _keep_previous(target)
        atomic_write_bytes(target, buffer.getvalue())


def previous_path(path: Path) -> Path:
    """Where :class:`AtomicCheckpointIO` keeps the file it replaces at ``path``."""
    return path.with_name(f"{path.stem}.prev{path.suffix}")


def _keep_previous(path: Path) -> None:
    previous = previous_path(path)
    link = previous.with_name(f".{previous.name}.tmp")
    try:
        # A second name for the old file: ``path`` exists at every moment, old or new.
        link.unlink(missing_ok=True)
        os.link(path, link)
        os.replace(link, previous)
    except OSError:
        # No hard links on this file system: for a moment only the previous file exists,
        # which --resume falls back to.
        os.replace(path, previous)


class LastCheckpoint(Callback):
    """Keeps ``last.ckpt`` current: every ``every_n_steps`` optimiser steps (0: never), after
    each training epoch (its validation included) and when training ends."""

    def __init__(self, path: Path, every_n_steps: int) -> None:
        self.path = path
        self.every_n_steps = every_n_steps
        self._saved_step = -1

    def _save(self, trainer: pl.Trainer) -> None:
        # The full state (optimiser, loops) that --resume needs; said explicitly, or Lightning
        # logs a line about its default at every save.
        trainer.save_checkpoint(self.path, weights_only=False)
        self._saved_step = trainer.global_step

    def on_train_batch_end(
        self,
        trainer: pl.Trainer,
        pl_module: pl.LightningModule,
        outputs: Any,
        batch: Any,
        batch_idx: int,
    ) -> None:
        n, step = self.every_n_steps, trainer.global_step
        if n and step % n == 0 and step != self._saved_step:
            self._save(trainer)

    def on_train_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        # Also when a step checkpoint has this step: that one was taken inside the epoch.
        self._save(trainer)

    def on_train_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.global_step != self._saved_step:
            self._save(trainer)


class ResumePoint(NamedTuple):
    path: Path
    """The checkpoint to continue from: ``last.ckpt`` or, if it is unreadable, the previous."""
    global_step: int
    unreadable: Path | None
    """``last.ckpt`` when it could not be read (it is moved aside before training goes on)."""


def read_checkpoint(path: Path) -> dict[str, Any]:
    """A training checkpoint of ``egonemo train``, or an :class:`EgonemoError` naming the file."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a truncated archive, a bad pickle, an I/O error: all unreadable
        reason = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise EgonemoError(
            f"{path} cannot be read as a checkpoint ({type(err).__name__}: {reason}); it is "
            "probably truncated or damaged"
        ) from err
    needed = ("state_dict", "optimizer_states", "loops", "global_step", "egonemo")
    missing = [k for k in needed if not isinstance(checkpoint, dict) or k not in checkpoint]
    if missing:
        raise EgonemoError(
            f"{path} is not a training checkpoint of egonemo train (it lacks {', '.join(missing)})"
        )
    return checkpoint  # type: ignore[no-any-return]


def find_resume_point(
    ckpt_dir: Path, module: EgoNeMoModule, data_manifest_hash: str | None = None
) -> ResumePoint:
    """The checkpoint ``--resume`` continues, checked against the module about to train (its
    config and weights); an unreadable or missing ``last.ckpt`` falls back to the previous."""
    last, previous = ckpt_dir / LAST_NAME, ckpt_dir / PREVIOUS_NAME
    if not last.is_file() and not previous.is_file():
        raise EgonemoError(f"--resume: {last} does not exist; start the run without --resume")
    problems = [] if last.is_file() else [f"{last} does not exist"]
    for path in (last, previous):
        if not path.is_file():
            continue
        try:
            checkpoint = read_checkpoint(path)
        except EgonemoError as err:
            problems.append(str(err))
            continue
        _check_checkpoint(path, checkpoint, module, data_manifest_hash)
        step = int(checkpoint["global_step"])
        if path != last:
            print(f"warning: {problems[0]}; resuming from {path} (step {step})", file=sys.stderr)
        return ResumePoint(path, step, last if path != last and last.is_file() else None)
    if not previous.is_file():
        problems.append(f"there is no {previous.name} to fall back to")
    raise EgonemoError("--resume: " + "; ".join(problems))


def _check_checkpoint(
    path: Path,
    checkpoint: Mapping[str, Any],
    module: EgoNeMoModule,
    data_manifest_hash: str | None,
) -> None:
    trained = checkpoint["egonemo"].get("config", {})
    config = config_to_dict(module.config)
    changed = differing_keys(trained, config)
    if changed:
        where = ("in the checkpoint", f"in {CONFIG_NAME}")
        details = [
            _change(f"experiment.{k}", lookup_dotted(trained, k), lookup_dotted(config, k), where)
            for k in changed
        ]
        raise EgonemoError(
            f"{path} was trained with other settings than the run's {CONFIG_NAME}:\n  "
            + "\n  ".join(details)
        )
    state, stored = module.state_dict(), checkpoint["state_dict"]
    wrong = [
        k
        for k in {*state, *stored}
        if k not in state or k not in stored or tuple(state[k].shape) != tuple(stored[k].shape)
    ]
    if wrong:
        raise EgonemoError(
            f"{path} holds weights of another network than the config builds (e.g. "
            f"{', '.join(sorted(wrong)[:3])}); resume it with the settings it was trained with"
        )
    trained_on = checkpoint["egonemo"].get("data_manifest_hash")
    if None not in (trained_on, data_manifest_hash) and trained_on != data_manifest_hash:
        print(
            f"warning: the data changed since {path} was written (its manifest hash "
            f"{trained_on}, now {data_manifest_hash}); training goes on with the data as it is",
            file=sys.stderr,
        )


def train(cfg: TrainConfig, resume: bool = False) -> RunResult:
    """Run (or resume) training; returns where the checkpoints are and the best validation NLL.

    With ``resume``, ``cfg`` may differ from the run's ``config.yaml`` only in
    :data:`RESUMABLE` settings. Every check comes before the first write into the run folder
    (a raw dataset's ``cache/`` aside, which is brought up to date first).
    """
    from egonemo.train.data import build_loaders
    from egonemo.train.module import VAL_MOVING_NLL, EgoNeMoModule

    out = Path(cfg.run.out)
    ckpt_dir = out / "checkpoints"
    last = ckpt_dir / LAST_NAME
    config_path = out / CONFIG_NAME
    saved: TrainConfig | None = None
    if resume:
        saved = read_run_config(out)
        problems = resume_conflicts(saved, cfg)
        if problems:
            raise EgonemoError(_refusal(config_path, problems))
    elif last.is_file() or (ckpt_dir / PREVIOUS_NAME).is_file():
        raise EgonemoError(
            f"{out} already holds a run ({ckpt_dir}); pass --resume to continue it or choose "
            "another --out"
        )
    exp = cfg.experiment
    cache = ensure_cache(
        cfg.run.data,
        out / "cache",
        scan_every=exp.data.frame_stride,
        workers=cfg.run.preprocess_workers,
        progress=cfg.run.progress_bar,
    )
    loaders = build_loaders(
        cache,
        exp,
        num_val_sequences=cfg.run.val_sequences,
        limit_scans=cfg.run.limit_scans,
        workers=cfg.run.workers,
    )
    pl.seed_everything(exp.seed, workers=True, verbose=False)
    module = EgoNeMoModule(
        exp,
        seed=exp.seed,
        data_manifest_hash=loaders.manifest_hash,
        training_places=place_keys(
            cache_world(cache), [*loaders.train_sequences, *loaders.val_sequences]
        ),
    )
    start = find_resume_point(ckpt_dir, module, loaders.manifest_hash) if resume else None
    init_step = None
    if cfg.run.init_from and start is None:
        init_step = load_initial_weights(module, cfg.run.init_from)
    monitor = VAL_MOVING_NLL if loaders.val is not None else "train/loss"
    trainer, best = _trainer(cfg, monitor)
    # Checked: from here on the run folder is written.
    if start is not None and start.unreadable is not None:
        os.replace(start.unreadable, start.unreadable.with_name(f"{LAST_NAME}.unreadable"))
    if saved is None or config_to_dict(cfg) != config_to_dict(saved):
        save_config(cfg, config_path)
    print(
        f"training on {len(loaders.train.dataset)} scans of {len(loaders.train_sequences)} "  # type: ignore[arg-type]
        f"sequences; sanity check on {', '.join(loaders.val_sequences) or 'none'}"
        + ("" if start is None else f"; resuming {start.path} at step {start.global_step}")
        + (
            ""
            if init_step is None
            else f"; starting from the weights of {cfg.run.init_from} (its step {init_step})"
        )
    )
    trainer.fit(
        module,
        train_dataloaders=loaders.train,
        val_dataloaders=loaders.val,
        ckpt_path=None if start is None else str(start.path),
    )
    best_score = best.best_model_score
    return RunResult(
        best_checkpoint=Path(best.best_model_path) if best.best_model_path else None,
        last_checkpoint=last,
        best_val_nll=None if best_score is None or monitor != VAL_MOVING_NLL else float(best_score),
        epochs=trainer.current_epoch,
        steps=trainer.global_step,
    )


def load_initial_weights(module: EgoNeMoModule, spec: str) -> int:
    """Load the network weights of checkpoint ``spec`` (a path or ``pretrained:NAME``) into
    ``module`` for fine-tuning; returns the step they were saved at.

    Raises :class:`~egonemo.config.ConfigError` naming ``run.init_from`` when the checkpoint's
    network settings differ from the run's (``precision`` and ``canonical`` may differ: they
    change no weight, so a model may be fine-tuned into a canonical frame).
    """
    from egonemo.model.estimator import load_checkpoint
    from egonemo.pretrained import resolve_checkpoint

    payload, config = load_checkpoint(resolve_checkpoint(spec))

    def weights_of(model: ModelConfig) -> dict[str, Any]:
        # Neither the arithmetic nor the frame a scan is read in changes a weight.
        return config_to_dict(dataclasses.replace(model, precision="auto", canonical="none"))

    wrong = differing_keys(
        weights_of(config.model), weights_of(module.config.model), prefix="experiment.model."
    )
    if wrong:
        raise ConfigError(
            f"run.init_from={spec}: its network differs from the run's in "
            f"{', '.join(wrong[:5])}{' …' if len(wrong) > 5 else ''}; train with its settings "
            "(e.g. --config configs/pretrained.yaml for the packaged model)"
        )
    module.model.load_state_dict(payload["state_dict"])
    return int(payload["step"])


def _trainer(cfg: TrainConfig, monitor: str) -> tuple[pl.Trainer, ModelCheckpoint]:
    """The Lightning trainer of a run, and its ``best.ckpt`` callback chosen by ``monitor``."""
    from lightning.fabric.utilities.exceptions import MisconfigurationException
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

    out = Path(cfg.run.out)
    exp = cfg.experiment
    best = ModelCheckpoint(
        dirpath=out / "checkpoints",
        filename="best",
        monitor=monitor,
        mode="min",
        save_top_k=1,
        save_last=False,
        enable_version_counter=False,
    )
    # Before the weight averaging: at the end of training that copies the average into the
    # model, and last.ckpt should hold the weights training goes on from.
    callbacks: list[Any] = [
        best,
        LastCheckpoint(out / "checkpoints" / LAST_NAME, cfg.run.checkpoint_every_n_steps),
    ]
    if exp.optim.ema_decay > 0:
        from lightning.pytorch.callbacks import WeightAveraging
        from torch.optim.swa_utils import get_ema_multi_avg_fn

        # Validation and the checkpoints it writes see the averaged weights.
        ema = get_ema_multi_avg_fn(exp.optim.ema_decay)  # type: ignore[no-untyped-call]
        callbacks.append(WeightAveraging(multi_avg_fn=ema))
    try:
        trainer = pl.Trainer(
            max_epochs=exp.optim.epochs if cfg.run.max_epochs is None else cfg.run.max_epochs,
            accelerator=cfg.run.accelerator,
            devices=cfg.run.lightning_devices(),
            strategy=cfg.run.strategy,
            num_nodes=cfg.run.num_nodes,
            default_root_dir=out,
            logger=[
                # A new version folder per (re)start, so resuming never overwrites earlier logs;
                # the steps go on from the checkpoint's. Flushed at every logged step.
                CSVLogger(out / "logs", name="csv"),
                TensorBoardLogger(out / "logs", name="tensorboard", default_hp_metric=False),
            ],
            callbacks=callbacks,
            plugins=[AtomicCheckpointIO()],
            enable_progress_bar=cfg.run.progress_bar,
            log_every_n_steps=1,
            deterministic=False,
        )
    except (MisconfigurationException, ValueError, ImportError) as err:
        # e.g. run.accelerator=gpu without one, an unknown strategy, a missing backend
        raise EgonemoError(f"run.accelerator/devices/strategy/num_nodes: {err}") from err
    return trainer, best
