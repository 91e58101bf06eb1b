"""The torch dataset of cached scan records, with the paper's augmentation and grid sampling.

Records are read lazily from memory-mapped shards (:mod:`egonemo.data.cache`). Each item can be
turned by a random azimuth about the sensor with the model's
:func:`~egonemo.model.augment.rotate_sample`: points, motion samples (positions *and* headings,
wrapped to [0, 2π)) and the three maps turn together, so a person walking along a wall still
walks along it. Points and samples pushed out of the 20 m square by the turn are dropped; maps
are resampled at the nearest cell (moved, not blurred), and cells whose source lies outside the
crop read 0 / unseen and are marked False in ``ScanItem.frequency_valid`` (the frequency losses
leave them out). Grid sampling (§3.2.2, :func:`~egonemo.model.sampling.grid_sampling_mask`) then
keeps at most one motion sample per cell of ``grid_cell_m``, chosen afresh each epoch.

Randomness is a function of (seed, epoch, index) only (:func:`item_generator`), so it is
reproducible with any number of DataLoader workers; call :meth:`ScanRecordDataset.set_epoch` at
the start of each epoch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from egonemo.data.cache import Shard, read_manifest
from egonemo.data.grid import BEV_CELL_M, BEV_CELLS, CROP_SIZE_M
from egonemo.data.records import ScanRecord
from egonemo.data.splits import in_split
from egonemo.errors import DataError
from egonemo.model.augment import random_yaw, rotate_sample
from egonemo.model.batch import ScanSample
from egonemo.model.bev import BEVGrid
from egonemo.model.canonical import canonical_turn
from egonemo.model.sampling import grid_sampling_mask


@dataclass(frozen=True)
class DatasetConfig:
    """How cached records are served for training."""

    splits: tuple[str, ...] = ("train",)
    """Manifest splits to serve (``train``, ``test_known``, ``test_unknown`` — which includes
    ``test_unknown_families`` and ``test_unknown_locations`` —; SiT: ``test``...)."""
    sequences: tuple[str, ...] = ()
    """Only these manifest keys (``<split root>/<sequence>``) of those splits; empty: all."""
    random_rotation: bool = True
    """Turn each item by a uniform random azimuth (the paper trains under random rotations)."""
    canonical: bool = False
    """Turn each item into its canonical frame, walls at 45° to the grid
    (:func:`egonemo.model.canonical.canonical_turn`; for ``model.canonical: diagonal-walls``);
    with ``random_rotation``, a random quarter turn on top instead of a uniform azimuth."""
    grid_sampling: bool = True
    """Keep at most one motion sample per grid cell (the paper's GS)."""
    grid_cell_m: float = 0.2
    """Cell side of grid sampling (the paper does not state it; the BEV cell by default)."""
    seed: int = 0
    """Seed of rotations and grid-sampling choices (combined with the epoch and item index)."""

    def __post_init__(self) -> None:
        if not 0 < self.grid_cell_m <= CROP_SIZE_M:
            raise ValueError("grid_cell_m must be in (0, 20] m")


class ScanItem(NamedTuple):
    """One record as tensors, in the (possibly rotated) base frame."""

    points: torch.Tensor
    """(N, 4) float32 x, y, z, intensity."""
    sample_xy: torch.Tensor
    """(M, 2) float32."""
    sample_speed_mps: torch.Tensor
    """(M,) float32."""
    sample_heading_rad: torch.Tensor
    """(M,) float32 in [0, 2π)."""
    frequency: torch.Tensor
    """(100, 100) float32 in [0, 1], indexed [iy, ix] (:mod:`egonemo.data.grid`)."""
    visibility: torch.Tensor
    """(100, 100) bool."""
    occupancy: torch.Tensor
    """(100, 100) bool."""
    frequency_valid: torch.Tensor
    """(100, 100) bool, False for cells without a frequency label (the corners a rotation
    brings in from outside the crop); all True without rotation."""
    rotation_rad: float
    """The azimuth the item was turned by (0 without augmentation)."""
    sequence: str
    frame_id: int


class ScanBatch(NamedTuple):
    """A collated batch: variable-size clouds and samples concatenated with batch indices."""

    points: torch.Tensor
    """(P, 4) float32, all items' points."""
    points_batch: torch.Tensor
    """(P,) int64 item index of each point."""
    sample_xy: torch.Tensor
    """(S, 2) float32."""
    sample_speed_mps: torch.Tensor
    """(S,) float32."""
    sample_heading_rad: torch.Tensor
    """(S,) float32."""
    sample_batch: torch.Tensor
    """(S,) int64 item index of each sample."""
    frequency: torch.Tensor
    """(B, 100, 100) float32."""
    visibility: torch.Tensor
    """(B, 100, 100) bool."""
    occupancy: torch.Tensor
    """(B, 100, 100) bool."""
    frequency_valid: torch.Tensor
    """(B, 100, 100) bool."""
    rotation_rad: torch.Tensor
    """(B,) float32."""
    sequences: list[str]
    frame_ids: torch.Tensor
    """(B,) int64."""


GRID = BEVGrid(extent_m=CROP_SIZE_M, cell_m=BEV_CELL_M)
"""The crop and BEV grid of the records (:mod:`egonemo.data.grid`), for the model's functions."""


def item_generator(seed: int, epoch: int, index: int) -> torch.Generator:
    """The generator of one item's rotation and grid sampling: a function of its arguments only."""
    state = np.random.SeedSequence([seed, epoch, index]).generate_state(1, np.uint64)[0]
    return torch.Generator().manual_seed(int(state))


def to_item(
    record: ScanRecord,
    angle_rad: float,
    grid_cell_m: float | None,
    generator: torch.Generator | None = None,
) -> ScanItem:
    """``record`` as tensors, turned by ``angle_rad`` about the sensor, then grid-sampled.

    The turn is :func:`~egonemo.model.augment.rotate_sample` (none when ``angle_rad`` is 0:
    ``frequency_valid`` is then all True). Grid sampling is
    :func:`~egonemo.model.sampling.grid_sampling_mask` with cells of ``grid_cell_m`` metres,
    drawing from ``generator``; ``grid_cell_m=None`` keeps every sample.
    """
    motion = np.column_stack(
        [record.sample_xy, record.sample_speed_mps, record.sample_heading_rad]
    )  # (M, 4)
    sample = ScanSample(
        points=torch.from_numpy(np.array(record.points, dtype=np.float32)),
        motion=torch.from_numpy(np.array(motion, dtype=np.float32)),
        frequency_score=torch.from_numpy(np.array(record.frequency, dtype=np.float32)),
        visible=torch.from_numpy(np.array(record.visibility, dtype=bool)),
        occupancy=torch.from_numpy(np.array(record.occupancy, dtype=np.float32))[None],
        frequency_valid=torch.ones(BEV_CELLS, BEV_CELLS, dtype=torch.bool),
    )
    if angle_rad != 0.0:
        sample = rotate_sample(sample, angle_rad, GRID)
    motion_t = sample.motion
    if grid_cell_m is not None:
        everything = torch.ones(1, len(motion_t), dtype=torch.bool)
        keep = grid_sampling_mask(motion_t[None, :, :2], everything, grid_cell_m, generator)
        motion_t = motion_t[keep[0]]
    assert sample.frequency_score is not None and sample.visible is not None
    assert sample.occupancy is not None and sample.frequency_valid is not None
    return ScanItem(
        points=sample.points,
        sample_xy=motion_t[:, :2].contiguous(),
        sample_speed_mps=motion_t[:, 2].contiguous(),
        sample_heading_rad=motion_t[:, 3].contiguous(),
        frequency=sample.frequency_score,
        visibility=sample.visible,
        occupancy=sample.occupancy[0] > 0,
        frequency_valid=sample.frequency_valid,
        rotation_rad=angle_rad,
        sequence=record.sequence,
        frame_id=record.frame_id,
    )


class ScanRecordDataset(torch.utils.data.Dataset[ScanItem]):
    """Scan records of a preprocessed cache, filtered by split."""

    def __init__(self, cache_dir: str | Path, cfg: DatasetConfig | None = None) -> None:
        self.cache_dir = Path(cache_dir)
        self.cfg = cfg or DatasetConfig()
        entries = read_manifest(self.cache_dir)
        if not entries:
            raise DataError(f"{self.cache_dir} holds no manifest; run `egonemo preprocess` first")
        self._shard_paths: list[Path] = []
        self._expected: list[tuple[str, int]] = []
        self._index: list[tuple[int, int]] = []
        for key, entry in sorted(entries.items()):
            if entry.shard is None or not any(in_split(entry.split, s) for s in self.cfg.splits):
                continue
            if self.cfg.sequences and key not in self.cfg.sequences:
                continue
            shard_id = len(self._shard_paths)
            self._shard_paths.append(self.cache_dir / entry.shard)
            self._expected.append((entry.config_hash, entry.num_records))
            self._index += [(shard_id, j) for j in range(entry.num_records)]
        self._shards: dict[int, Shard] = {}
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Draw new rotations and grid samples for this epoch."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self._index)

    def record(self, index: int) -> ScanRecord:
        """The stored (unaugmented) record of item ``index``."""
        shard_id, j = self._index[index]
        if shard_id not in self._shards:  # opened lazily, so each DataLoader worker maps its own
            self._shards[shard_id] = self._open(shard_id)
        return self._shards[shard_id].record(j)

    def _open(self, shard_id: int) -> Shard:
        """A shard, checked against its manifest entry (a cheap check: no hashing)."""
        path = self._shard_paths[shard_id]
        shard = Shard(path)
        config_hash, num_records = self._expected[shard_id]
        if len(shard) != num_records or shard.config_hash != config_hash:
            raise DataError(
                f"shard {path} does not match {self.cache_dir}/manifest.json ({len(shard)} "
                f"records made with config {shard.config_hash or '?'}; the manifest says "
                f"{num_records} with {config_hash}); rerun `egonemo preprocess` to rebuild it"
            )
        return shard

    def __getitem__(self, index: int) -> ScanItem:
        generator = item_generator(self.cfg.seed, self.epoch, index)
        record = self.record(index)
        if self.cfg.canonical:
            quarter = (
                int(torch.randint(4, (), generator=generator)) if self.cfg.random_rotation else 0
            )
            points = torch.from_numpy(np.array(record.points[:, :3], dtype=np.float32))
            angle = canonical_turn(points, GRID) + quarter * math.pi / 2
        else:
            angle = random_yaw(generator) if self.cfg.random_rotation else 0.0
        cell_m = self.cfg.grid_cell_m if self.cfg.grid_sampling else None
        return to_item(record, angle, cell_m, generator)


def collate_scans(items: Sequence[ScanItem]) -> ScanBatch:
    """Concatenate clouds and samples (with batch indices); stack the maps."""

    def index(counts: list[int]) -> torch.Tensor:
        return torch.repeat_interleave(torch.arange(len(counts)), torch.tensor(counts))

    return ScanBatch(
        points=torch.cat([it.points for it in items]),
        points_batch=index([len(it.points) for it in items]),
        sample_xy=torch.cat([it.sample_xy for it in items]),
        sample_speed_mps=torch.cat([it.sample_speed_mps for it in items]),
        sample_heading_rad=torch.cat([it.sample_heading_rad for it in items]),
        sample_batch=index([len(it.sample_xy) for it in items]),
        frequency=torch.stack([it.frequency for it in items]),
        visibility=torch.stack([it.visibility for it in items]),
        occupancy=torch.stack([it.occupancy for it in items]),
        frequency_valid=torch.stack([it.frequency_valid for it in items]),
        rotation_rad=torch.tensor([it.rotation_rad for it in items], dtype=torch.float32),
        sequences=[it.sequence for it in items],
        frame_ids=torch.tensor([it.frame_id for it in items], dtype=torch.int64),
    )
