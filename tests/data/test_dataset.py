from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from egonemo.data.dataset import (
    DatasetConfig,
    ScanRecordDataset,
    augment,
    collate_scans,
    grid_sample,
    rotate_map,
)
from egonemo.data.grid import BEV_CELLS, cell_index
from egonemo.data.preprocess import PreprocessConfig, preprocess
from egonemo.data.records import ScanRecord

from .jrdb_fixture import small_dataset


def _wall_record() -> ScanRecord:
    """A wall along +x at y = 1 and a person walking along it (heading 0) at (3, 0.5)."""
    wall_x = np.linspace(0.05, 6.05, 61)
    points = np.column_stack([wall_x, np.full(61, 1.05), np.zeros(61), np.ones(61)])
    occupancy = np.zeros((BEV_CELLS, BEV_CELLS), bool)
    iy, ix = cell_index(points)
    occupancy[iy, ix] = True
    frequency = np.zeros((BEV_CELLS, BEV_CELLS), np.float32)
    frequency[52, 65] = 0.8  # the cell at (3.1, 0.5)
    return ScanRecord(
        sequence="s",
        frame_id=0,
        t_s=0.0,
        world_T_base=np.eye(4),
        points=points.astype(np.float32),
        sample_xy=np.array([[3.1, 0.5]], np.float32),
        sample_speed_mps=np.array([1.2], np.float32),
        sample_heading_rad=np.array([0.0], np.float32),
        sample_t_s=np.zeros(1),
        sample_track_id=np.zeros(1, np.int64),
        frequency=frequency,
        visibility=np.ones((BEV_CELLS, BEV_CELLS), bool),
        occupancy=occupancy,
        ground_z_m=-0.7,
    )


@pytest.mark.parametrize("angle", [math.pi / 2, 0.7, 4.0], ids=["90deg", "0.7rad", "4rad"])
def test_rotation_keeps_heading_relative_to_geometry(angle: float) -> None:
    r = augment(_wall_record(), angle)
    wall = r.points[:, :2]
    direction = wall[-1] - wall[0]
    wall_angle = math.atan2(direction[1], direction[0])
    heading = float(r.sample_heading_rad[0])
    assert math.cos(heading - wall_angle) == pytest.approx(1.0, abs=1e-6)  # still along the wall
    # Same distance from the wall line before and after (0.55 m, on the same side).
    normal = np.array([-math.sin(wall_angle), math.cos(wall_angle)])
    assert float((wall[0] - r.sample_xy[0]) @ normal) == pytest.approx(0.55, abs=1e-5)
    assert r.sample_speed_mps[0] == pytest.approx(1.2)


def test_rotation_turns_the_maps_with_the_points() -> None:
    r = augment(_wall_record(), math.pi / 2)
    # (3.1, 0.5) -> (-0.5, 3.1): cell iy = 65, ix = 47.
    assert r.frequency[65, 47] == pytest.approx(0.8)
    assert r.frequency.sum() == pytest.approx(0.8)
    iy, ix = cell_index(r.points)
    assert r.occupancy[iy, ix].all() and r.occupancy.sum() == len(set(zip(iy, ix, strict=True)))
    # Corners of the square come from outside the crop after a 45° turn: unseen.
    turned = rotate_map(np.ones((BEV_CELLS, BEV_CELLS), bool), math.pi / 4, order=0)
    assert not turned[0, 0] and turned[50, 50]


def test_grid_sampling_keeps_at_most_one_sample_per_cell() -> None:
    rng = np.random.default_rng(0)
    xy = np.vstack([rng.uniform(1.0, 1.2, (50, 2)), rng.uniform(-3.0, -2.5, (50, 2))])
    chosen = grid_sample(xy, 0.2, np.random.default_rng(1))
    cells = {tuple(c) for c in np.floor((xy[chosen] + 10) / 0.2).astype(int)}
    all_cells = {tuple(c) for c in np.floor((xy + 10) / 0.2).astype(int)}
    assert len(chosen) == len(cells) == len(all_cells)  # one per occupied cell
    other = grid_sample(xy, 0.2, np.random.default_rng(2))
    assert not np.array_equal(chosen, other)  # a fresh choice with fresh randomness


def test_dataset_items_and_collate(tmp_path: Path) -> None:
    small_dataset(tmp_path / "data")
    small_dataset(tmp_path / "data", name="seq-b")
    preprocess(tmp_path / "data", tmp_path / "cache", PreprocessConfig(), progress=False)
    ds = ScanRecordDataset(tmp_path / "cache", DatasetConfig(grid_cell_m=0.5))
    assert len(ds) == 8
    item = ds[1]
    assert item.points.dtype == torch.float32 and item.points.shape[1] == 4
    assert item.frequency.shape == (100, 100) and item.visibility.dtype == torch.bool
    assert ds[1].rotation_rad == item.rotation_rad  # deterministic within an epoch
    ds.set_epoch(1)
    assert ds[1].rotation_rad != item.rotation_rad
    batch = collate_scans([ds[0], ds[1], ds[5]])
    assert batch.frequency.shape == (3, 100, 100)
    assert batch.points_batch.tolist() == sorted(batch.points_batch.tolist())
    assert int((batch.points_batch == 2).sum()) == len(ds[5].points)
    assert len(batch.sample_batch) == len(batch.sample_xy) == len(batch.sample_heading_rad)
    loader = torch.utils.data.DataLoader(ds, batch_size=4, collate_fn=collate_scans)
    assert sum(len(b.sequences) for b in loader) == 8
    assert len(ScanRecordDataset(tmp_path / "cache", DatasetConfig(splits=("test_known",)))) == 0
