from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from egonemo.data.dataset import (
    DatasetConfig,
    ScanItem,
    ScanRecordDataset,
    collate_scans,
    item_generator,
    to_item,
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


def _turned(angle: float) -> ScanItem:
    return to_item(_wall_record(), angle, None)


@pytest.mark.parametrize("angle", [math.pi / 2, 0.7, 4.0], ids=["90deg", "0.7rad", "4rad"])
def test_rotation_keeps_heading_relative_to_geometry(angle: float) -> None:
    r = _turned(angle)
    wall = r.points[:, :2].double().numpy()
    direction = wall[-1] - wall[0]
    wall_angle = math.atan2(direction[1], direction[0])
    heading = float(r.sample_heading_rad[0])
    assert 0 <= heading < 2 * math.pi
    assert math.cos(heading - wall_angle) == pytest.approx(1.0, abs=1e-6)  # still along the wall
    # Same distance from the wall line before and after (0.55 m, on the same side).
    normal = np.array([-math.sin(wall_angle), math.cos(wall_angle)])
    xy = r.sample_xy[0].double().numpy()
    assert float((wall[0] - xy) @ normal) == pytest.approx(0.55, abs=1e-5)
    assert float(r.sample_speed_mps[0]) == pytest.approx(1.2)


def test_quarter_turn_by_hand() -> None:
    record = _wall_record()
    record = dataclasses.replace(
        record,
        sample_xy=np.array([[1.0, 0.0], [3.1, 0.5]], np.float32),
        sample_speed_mps=np.array([0.5, 1.2], np.float32),
        sample_heading_rad=np.array([0.0, 5.0], np.float32),
        sample_t_s=np.zeros(2),
        sample_track_id=np.zeros(2, np.int64),
    )
    r = to_item(record, math.pi / 2, None)
    # R(90°): (x, y) -> (-y, x); headings + π/2, wrapped.
    torch.testing.assert_close(r.sample_xy, torch.tensor([[0.0, 1.0], [-0.5, 3.1]]))
    torch.testing.assert_close(
        r.sample_heading_rad, torch.tensor([math.pi / 2, 5.0 + math.pi / 2 - 2 * math.pi])
    )
    # The frequency cell iy 52, ix 65 (centre (3.1, 0.5)) -> (-0.5, 3.1): iy 65, ix 47; moved
    # whole, not blurred over its neighbours.
    assert r.frequency[65, 47].item() == pytest.approx(0.8)
    assert int((r.frequency > 0).sum()) == 1 and r.frequency.sum().item() == pytest.approx(0.8)
    iy, ix = cell_index(r.points.numpy())
    assert r.occupancy[iy, ix].all() and r.occupancy.sum() == len(set(zip(iy, ix, strict=True)))
    assert r.frequency_valid.all() and r.visibility.all()  # a quarter turn loses no cell


def test_oblique_turn_marks_the_corners_invalid_and_does_not_blur() -> None:
    r = _turned(math.pi / 4)
    # Cell (0, 0), centre (-9.9, -9.9), comes from R(-45°)·centre = (-14.0, 0): outside.
    assert not r.frequency_valid[0, 0] and not r.frequency_valid[99, 99]
    assert not r.frequency_valid[0, 99] and not r.frequency_valid[99, 0]
    assert r.frequency_valid[50, 50] and r.frequency_valid[0, 50]  # (0.1, -9.9) <- (-6.9, -7.1)
    assert not r.visibility[0, 0] and r.visibility[50, 50]  # corners read unseen
    moved = r.frequency[r.frequency > 0]  # nearest cell: the value itself, never a blend
    assert len(moved) >= 1 and (moved == torch.tensor(0.8)).all()
    assert to_item(_wall_record(), 0.0, None).frequency_valid.all()


def test_points_and_samples_leaving_the_crop_are_dropped() -> None:
    record = dataclasses.replace(
        _wall_record(),
        points=np.array([[9.5, 9.5, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]], np.float32),
        sample_xy=np.array([[-9.5, 9.5], [0.0, 2.0]], np.float32),
        sample_speed_mps=np.array([1.0, 2.0], np.float32),
        sample_heading_rad=np.zeros(2, np.float32),
        sample_t_s=np.zeros(2),
        sample_track_id=np.zeros(2, np.int64),
    )
    r = to_item(record, math.pi / 4, None)  # the corners (±9.5, 9.5) turn to |·| = 13.4 m
    torch.testing.assert_close(r.points[:, :2], torch.tensor([[0.5**0.5, 0.5**0.5]]))
    torch.testing.assert_close(r.sample_xy, torch.tensor([[-(2.0**0.5), 2.0**0.5]]))
    assert r.sample_speed_mps.tolist() == [2.0]


def _clustered_record() -> ScanRecord:
    """Samples in three 0.2 m cells: 20 in (1.0..1.2)², 10 in (-3.0..-2.8)², 1 at (5.1, 0.1)."""
    rng = np.random.default_rng(0)
    xy = np.vstack([rng.uniform(1.01, 1.19, (20, 2)), rng.uniform(-2.99, -2.81, (10, 2))])
    xy = np.vstack([xy, [[5.1, 0.1]]]).astype(np.float32)
    return dataclasses.replace(
        _wall_record(),
        sample_xy=xy,
        sample_speed_mps=np.arange(31, dtype=np.float32),  # identifies each sample
        sample_heading_rad=np.zeros(31, np.float32),
        sample_t_s=np.zeros(31),
        sample_track_id=np.zeros(31, np.int64),
    )


def test_grid_sampling_keeps_one_sample_per_occupied_cell() -> None:
    record = _clustered_record()
    for index in range(10):
        r = to_item(record, 0.0, 0.2, item_generator(0, 0, index))
        ids = r.sample_speed_mps.long()
        assert len(ids) == 3  # one per occupied cell
        assert 0 <= ids[0] < 20 and 20 <= ids[1] < 30 and ids[2] == 30  # in order
    picks = {
        int(to_item(record, 0.0, 0.2, item_generator(0, e, 0)).sample_speed_mps[0])
        for e in range(10)
    }
    assert len(picks) > 1  # a fresh choice each epoch
    assert len(to_item(record, 0.0, None).sample_xy) == 31


def test_dataset_items_and_collate(tmp_path: Path) -> None:
    small_dataset(tmp_path / "data")
    small_dataset(tmp_path / "data", name="seq-b")
    preprocess(tmp_path / "data", tmp_path / "cache", PreprocessConfig(), progress=False)
    ds = ScanRecordDataset(tmp_path / "cache", DatasetConfig(grid_cell_m=0.5))
    assert len(ds) == 8
    item = ds[1]
    assert item.points.dtype == torch.float32 and item.points.shape[1] == 4
    assert item.frequency.shape == (100, 100) and item.visibility.dtype == torch.bool
    assert item.frequency_valid.shape == (100, 100) and item.frequency_valid.dtype == torch.bool
    assert ds[1].rotation_rad == item.rotation_rad  # deterministic within an epoch
    ds.set_epoch(1)
    assert ds[1].rotation_rad != item.rotation_rad
    batch = collate_scans([ds[0], ds[1], ds[5]])
    assert batch.frequency.shape == batch.frequency_valid.shape == (3, 100, 100)
    assert batch.points_batch.tolist() == sorted(batch.points_batch.tolist())
    assert int((batch.points_batch == 2).sum()) == len(ds[5].points)
    assert len(batch.sample_batch) == len(batch.sample_xy) == len(batch.sample_heading_rad)
    loader = torch.utils.data.DataLoader(ds, batch_size=4, collate_fn=collate_scans)
    assert sum(len(b.sequences) for b in loader) == 8
    assert len(ScanRecordDataset(tmp_path / "cache", DatasetConfig(splits=("test_known",)))) == 0


def test_items_depend_only_on_seed_epoch_and_index(tmp_path: Path) -> None:
    small_dataset(tmp_path / "data")
    preprocess(tmp_path / "data", tmp_path / "cache", PreprocessConfig(), progress=False)
    cfg = DatasetConfig(grid_cell_m=0.2, seed=3)
    a = ScanRecordDataset(tmp_path / "cache", cfg)
    a.set_epoch(2)
    first = a[1]
    _ = [a[i] for i in range(len(a))]  # other items drawn in between change nothing
    b = ScanRecordDataset(tmp_path / "cache", cfg)  # e.g. in another DataLoader worker
    b.set_epoch(2)
    for item in (a[1], b[1]):
        assert item.rotation_rad == first.rotation_rad
        for name in ("points", "sample_xy", "sample_heading_rad", "frequency", "frequency_valid"):
            assert torch.equal(getattr(item, name), getattr(first, name))
    cells = torch.floor(first.sample_xy / 0.2).long()
    assert len(torch.unique(cells, dim=0)) == len(cells)  # at most one sample per cell
    record = a.record(1)
    assert len(first.sample_xy) <= len(record.sample_xy)
