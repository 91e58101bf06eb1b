"""From a dataset folder to training and validation loaders of model batches.

``--data`` may be a preprocessed cache (it holds ``manifest.json``) or a raw dataset (JRDB,
or the synthetic world, which writes JRDB): a raw one is preprocessed first into
``<run>/cache`` (a rerun reuses what is current). The paper keeps a few training sequences
aside as a sanity check during training; they are picked here, deterministically from the seed.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from egonemo.data.cache import MANIFEST_NAME, read_manifest
from egonemo.data.dataset import DatasetConfig, ScanItem, ScanRecordDataset
from egonemo.errors import DataError
from egonemo.model.batch import Batch, ScanSample, collate
from egonemo.model.presets import EgoNeMoConfig


def to_sample(item: ScanItem) -> ScanSample:
    """A dataset item as the model's per-scan record (with the item's ``frequency_valid``).

    The occupancy image is left out: an occupancy-input model builds it from the points, the
    same way as at inference (the cached per-sequence image would not match what a deployed
    robot can compute from one scan).
    """
    motion = torch.stack(
        [
            item.sample_xy[:, 0],
            item.sample_xy[:, 1],
            item.sample_speed_mps,
            item.sample_heading_rad,
        ],
        dim=-1,
    )  # (M, 4)
    return ScanSample(
        points=item.points,
        motion=motion,
        frequency_score=item.frequency,
        visible=item.visibility,
        frequency_valid=item.frequency_valid,
    )


def model_collate(items: Sequence[ScanItem]) -> Batch:
    """``collate_fn`` turning dataset items into a model :class:`Batch`."""
    return collate([to_sample(it) for it in items])


class Loaders(NamedTuple):
    train: DataLoader[ScanItem]
    val: DataLoader[ScanItem] | None
    train_sequences: list[str]
    val_sequences: list[str]
    manifest_hash: str


def split_sequences(
    sequences: Sequence[str], num_val: int, seed: int
) -> tuple[list[str], list[str]]:
    """Training and held-out sanity sequences; at least one sequence always stays in training."""
    names = sorted(sequences)
    num_val = min(num_val, max(len(names) - 1, 0))
    rng = np.random.default_rng(seed)
    val = sorted(rng.choice(names, size=num_val, replace=False).tolist()) if num_val else []
    return [n for n in names if n not in val], val


def build_loaders(
    cache_dir: Path,
    config: EgoNeMoConfig,
    *,
    num_val_sequences: int,
    limit_scans: int | None,
    workers: int,
) -> Loaders:
    """Loaders over the cache's training split, with sanity sequences held out."""
    manifest = read_manifest(cache_dir)
    sequences = sorted(
        name for name, e in manifest.items() if e.split == "train" and e.num_records > 0
    )
    if not sequences:
        raise DataError(f"{cache_dir}: the cache has no training scans (split 'train')")
    if config.data.train_sequences:  # names, or cache keys (``<split root>/<name>``)
        wanted = set(config.data.train_sequences)
        chosen = [k for k in sequences if k in wanted or k.rsplit("/", 1)[-1] in wanted]
        found = set(chosen) | {k.rsplit("/", 1)[-1] for k in chosen}
        missing = sorted(wanted - found)
        if missing:
            raise DataError(
                f"{cache_dir}: data.train_sequences names {', '.join(missing)}, which the "
                "cache's train split lacks (or holds no scans of)"
            )
        sequences = chosen
    train_seqs, val_seqs = split_sequences(sequences, num_val_sequences, config.seed)
    train_cfg = DatasetConfig(
        splits=("train",),
        sequences=tuple(train_seqs),
        random_rotation=config.data.random_azimuth_rotation,
        canonical=config.model.canonical != "none",
        grid_sampling=config.loss.grid_sampling,
        grid_cell_m=config.loss.grid_sampling_cell_m,
        seed=config.seed,
    )
    dataset = ScanRecordDataset(cache_dir, train_cfg)
    train_set: torch.utils.data.Dataset[ScanItem] = dataset
    if limit_scans is not None and limit_scans < len(dataset):
        train_set = Subset(dataset, range(limit_scans))
    collate_fn = model_collate
    generator = torch.Generator().manual_seed(config.seed)
    # Workers are not persistent: each epoch pickles the dataset afresh, so the epoch that
    # EgoNeMoModule.on_train_epoch_start sets reaches them (new rotations and grid samples).
    train = DataLoader(
        train_set,
        batch_size=config.optim.batch_size,
        shuffle=True,
        generator=generator,
        num_workers=workers,
        collate_fn=collate_fn,
    )
    val = None
    if val_seqs:
        # Every sample of the held-out sequences, unrotated: comparable from epoch to epoch.
        val_cfg = dataclasses.replace(
            train_cfg, sequences=tuple(val_seqs), random_rotation=False, grid_sampling=False
        )
        val = DataLoader(
            ScanRecordDataset(cache_dir, val_cfg),
            batch_size=config.optim.batch_size,
            num_workers=workers,
            collate_fn=collate_fn,
        )
    return Loaders(train, val, train_seqs, val_seqs, manifest_digest(cache_dir))


def manifest_digest(cache_dir: Path) -> str:
    """Short hash of a cache's manifest file, stored in checkpoints to tie them to their data."""
    return hashlib.sha256((cache_dir / MANIFEST_NAME).read_bytes()).hexdigest()[:16]
