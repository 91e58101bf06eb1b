"""The canonical frame (egonemo.model.canonical): the wall direction of rooms built by hand,
its equivariance, and that datasets and estimators read a canonical model's scans in it."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from egonemo import MoDEstimator
from egonemo.data.dataset import DatasetConfig, ScanRecordDataset
from egonemo.data.preprocess import PreprocessConfig, preprocess
from egonemo.model.bev import BEVGrid
from egonemo.model.canonical import canonical_turn, wall_angle
from egonemo.model.ensemble import RotationEnsembleField, rotate_cloud
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig
from tests.data.jrdb_fixture import small_dataset

GRID = BEVGrid()


def _room(angle_deg: float, seed: int = 0) -> torch.Tensor:
    """A 14 m × 9 m room turned by ``angle_deg``, a pillar and a table inside; floor 0.74 m
    below the sensor, walls 2.5 m high."""
    rng = np.random.default_rng(seed)
    walls = []
    for (x0, y0), (x1, y1) in [
        ((-6, -4), (8, -4)),
        ((8, -4), (8, 5)),
        ((8, 5), (-6, 5)),
        ((-6, 5), (-6, -4)),
    ]:
        t = rng.uniform(0, 1, 3000)
        walls.append(np.column_stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)]))
    xy = np.concatenate([*walls, rng.uniform(2, 2.4, (300, 2))])
    z = rng.uniform(-0.7, 1.7, len(xy))
    floor = np.column_stack([rng.uniform(-6, 8, (6000, 1)), rng.uniform(-4, 5, (6000, 1))])
    xy = np.concatenate([xy, floor])
    z = np.concatenate([z, np.full(len(floor), -0.74) + rng.normal(0, 0.01, len(floor))])
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    cloud = np.column_stack([xy @ rot.T, z, np.zeros(len(z))]).astype(np.float32)
    return torch.from_numpy(cloud)


def _quarter_distance(a: float, b: float) -> float:
    """|a − b| modulo a quarter turn, radians in [0, π/4]."""
    d = (a - b) % (math.pi / 2)
    return min(d, math.pi / 2 - d)


@pytest.mark.parametrize("angle_deg", [0.0, 12.0, 33.0, -20.0, 61.0, 100.0])
def test_wall_angle_of_a_turned_room(angle_deg: float) -> None:
    got = wall_angle(_room(angle_deg), GRID)
    assert -math.pi / 4 <= got < math.pi / 4
    assert math.degrees(_quarter_distance(got, math.radians(angle_deg))) < 4.0
    # The canonical turn brings the walls to 45° to the grid.
    turn = canonical_turn(_room(angle_deg), GRID)
    assert math.degrees(_quarter_distance(math.radians(angle_deg) + turn, math.pi / 4)) < 4.0


def test_a_cloud_without_walls_has_angle_zero() -> None:
    floor = torch.zeros(500, 4)
    floor[:, :2] = torch.rand(500, 2) * 10 - 5
    floor[:, 2] = -0.74
    assert wall_angle(floor, GRID) == 0.0


def test_canonical_dataset_items_are_turned_into_the_canonical_frame(tmp_path: Path) -> None:
    small_dataset(tmp_path / "data")
    preprocess(tmp_path / "data", tmp_path / "cache", PreprocessConfig(), progress=False)
    fixed = ScanRecordDataset(
        tmp_path / "cache", DatasetConfig(canonical=True, random_rotation=False)
    )
    turned = ScanRecordDataset(tmp_path / "cache", DatasetConfig(canonical=True, seed=1))
    quarters = set()
    for i in range(len(fixed)):
        points = torch.from_numpy(np.array(fixed.record(i).points[:, :3], dtype=np.float32))
        turn = canonical_turn(points, GRID)
        assert fixed[i].rotation_rad == pytest.approx(turn, abs=1e-6)
        steps = (turned[i].rotation_rad - turn) / (math.pi / 2)
        assert steps == pytest.approx(round(steps), abs=1e-5) and 0 <= round(steps) <= 3
        quarters.add(round(steps))
    assert len(quarters) > 1  # a random quarter turn on top


def test_a_canonical_model_reads_each_scan_in_its_canonical_frame(
    make_config: Callable[..., EgoNeMoConfig],
) -> None:
    cfg = make_config("motion-gs-freq-pni")
    canonical = dataclasses.replace(
        cfg, model=dataclasses.replace(cfg.model, canonical="diagonal-walls")
    )
    model = EgoNeMo(cfg.model)
    model.train()
    scan = _room(25.0)
    with torch.no_grad():  # move the BN running statistics off their defaults
        model.encode([scan, _room(5.0, seed=1)])
    plain = MoDEstimator.from_model(model, cfg, device="cpu")
    turn = canonical_turn(scan, GRID)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-9, 9, (50, 2))
    xy = xy[np.hypot(*xy.T) < 9.5]
    speed, heading = rng.uniform(0.2, 2, len(xy)), rng.uniform(0, 2 * math.pi, len(xy))
    # By hand: the plain model on the turned cloud, positions turned, headings turned back.
    member = plain.estimate(rotate_cloud(scan, turn).numpy())
    c, s = math.cos(turn), math.sin(turn)
    want = member.log_prob(
        xy @ np.array([[c, -s], [s, c]]).T, speed, (heading + turn) % (2 * math.pi)
    )
    field = MoDEstimator.from_model(model, canonical, device="cpu").estimate(scan.numpy())
    assert isinstance(field, RotationEnsembleField) and field.angles == [pytest.approx(turn)]
    np.testing.assert_allclose(field.log_prob(xy, speed, heading), want, atol=1e-4)
    four = MoDEstimator.from_model(model, canonical, device="cpu", rotations=4).estimate(scan)
    assert isinstance(four, RotationEnsembleField)
    np.testing.assert_allclose(four.angles, [turn + k * math.pi / 2 for k in range(4)], atol=1e-6)
