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
from egonemo.model.canonical import (
    BAND_ABOVE_FLOOR_M,
    FLOOR_QUANTILE,
    _key_float,
    _quadrupled_gradient_sums,
    _select,
    _sortable_keys,
    band_image,
    canonical_turn,
    wall_angle,
    wall_angle_torch,
)
from egonemo.model.ensemble import RotationEnsembleField, rotate_cloud
from egonemo.model.network import EgoNeMo
from egonemo.model.occupancy import occupancy_image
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


def _cluttered(seed: int, n: int = 20_000) -> torch.Tensor:
    """A turned room of ``_room`` plus people-sized blobs and scattered clutter."""
    rng = np.random.default_rng(seed)
    room = _room(float(rng.uniform(-90, 90)), seed).numpy()
    blobs = rng.normal(0, 0.2, (n // 10, 4)) + np.append(rng.uniform(-9, 9, 2), [0.2, 0])
    clutter = np.column_stack([rng.uniform(-12, 12, (n, 2)), rng.uniform(-1, 2.5, (n, 2))])
    return torch.from_numpy(np.concatenate([room, blobs, clutter]).astype(np.float32))


def _on_cell_edges(seed: int) -> torch.Tensor:
    """Points exactly on cell edges and the crop's border, with heights exactly at the band's
    ends over an exactly flat floor: where float32 rounding decides."""
    rng = np.random.default_rng(seed)
    n = 4000
    xy = rng.integers(-52, 53, (n, 2)) * 0.2  # -10.4 .. 10.4 m, on the 0.2 m lattice
    z = np.where(rng.uniform(size=n) < 0.5, -0.74, -0.74 + rng.choice([0.3, 2.0, 0.29, 1.99], n))
    cloud = np.column_stack([xy, z, np.zeros(n)]).astype(np.float32)
    cloud[:8, :3] = [[np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf], [10, 0, 0.5]] * 2
    return torch.from_numpy(cloud)


def _float64_scan(seed: int) -> torch.Tensor:
    """A room in float64, offset so that its floor lies 1.3 m below the sensor."""
    cloud = _room(float(seed * 17), seed).double()
    cloud[:, 2] -= 0.56
    return cloud


CLOUDS: dict[str, Callable[[], torch.Tensor]] = {
    **{f"room-{a:g}deg": (lambda a=a: _room(a)) for a in (0.0, 12.0, 33.0, 45.0, -20.0, 100.0)},
    **{f"cluttered-{s}": (lambda s=s: _cluttered(s)) for s in range(4)},
    **{f"cell-edges-{s}": (lambda s=s: _on_cell_edges(s)) for s in range(2)},
    "float64": lambda: _float64_scan(3),
    "half-outside-the-crop": lambda: _room(30.0) * torch.tensor([2.0, 2.0, 1.0, 1.0]),
    "empty": lambda: torch.zeros(0, 4),
    "all-outside-the-crop": lambda: _room(0.0) + torch.tensor([30.0, 0.0, 0.0, 0.0]),
}


@pytest.mark.parametrize("make", CLOUDS.values(), ids=CLOUDS.keys())
def test_the_compiled_pass_is_the_torch_form(make: Callable[[], torch.Tensor]) -> None:
    cloud = make()
    want = occupancy_image([cloud], GRID, BAND_ABOVE_FLOOR_M, FLOOR_QUANTILE)
    np.testing.assert_array_equal(band_image(cloud, GRID), want[0, 0].numpy())
    assert wall_angle(cloud, GRID) == pytest.approx(wall_angle_torch(cloud, GRID), abs=1e-6)


@pytest.mark.parametrize(
    "values",
    [
        np.random.default_rng(0).normal(0, 1, 5000),
        np.random.default_rng(1).normal(-0.74, 0.01, 3000),  # a floor: one exponent, all < 0
        np.r_[np.full(2000, -0.72), np.random.default_rng(2).uniform(-1, 3, 1000)],  # ties
        np.array([3e38, -3e38, 1e-45, -1e-45, 0.0, -0.0, 1.0, -1.0, 2.5]),  # the extremes
        np.array([7.0]),
    ],
    ids=["normal", "floor", "ties", "extremes", "one"],
)
def test_radix_selection_is_the_sorted_order(values: np.ndarray) -> None:
    z = values.astype(np.float32)
    keys = _sortable_keys(z)
    distinct = np.unique(z)  # ascending, one of −0 and +0
    assert (np.diff(_sortable_keys(distinct).astype(np.int64)) > 0).all()
    assert [_key_float(k) for k in keys[:50]] == list(z[:50])
    ranks = np.unique(np.linspace(0, len(z) - 1, 25).astype(int))
    got = [_key_float(_select(keys, int(r))) for r in ranks]
    np.testing.assert_array_equal(got, np.sort(z)[ranks])


def test_the_band_constants_are_the_trained_ones() -> None:
    assert (BAND_ABOVE_FLOOR_M, FLOOR_QUANTILE) == ((0.3, 2.0), 0.1)


def _image(cells: list[tuple[int, int]], n: int = 9) -> np.ndarray:
    image = np.zeros((n, n), dtype=np.uint8)
    for iy, ix in cells:
        image[iy, ix] = 1
    return image


@pytest.mark.parametrize(
    ("cells", "want_s", "want_c"),
    [
        # One cell: its 8 neighbours' gradients are (±2, 0) and (0, ±2), each 2⁴ / 2² = 4,
        # and (±1, ±1), each (1 + i)⁴ / 2 = −2: Σ = 8·4 − 4·2 = 8, no sine part.
        ([(4, 4)], 0.0, 8.0),
        # Two cells side by side in x: along their row (±2, 0) four times, 4 each; the rows
        # above and below (1, ∓1), (1, ∓3), (−1, ∓3), (−1, ∓1), i.e. −2 + 2.8 + 2.8 − 2 each
        # ((1 − 3i)⁴ = 28 + 96i over 10; the rows' sine parts cancel): 16 + 2·1.6.
        ([(4, 4), (4, 5)], 0.0, 19.2),
    ],
    ids=["one-cell", "two-cells-along-x"],
)
def test_quadrupled_gradient_sums_by_hand(
    cells: list[tuple[int, int]], want_s: float, want_c: float
) -> None:
    s, c = _quadrupled_gradient_sums(_image(cells))
    assert (s, c) == pytest.approx((want_s, want_c))


def test_walls_along_the_grid_and_along_its_diagonal() -> None:
    """A wall in x (angle 0) and one along the diagonal (−π/4, the quarter turn's lower end)."""
    t = torch.linspace(-8, 8, 4000)
    floor = torch.stack([t.flip(0) * 0.5, t * 0.3, torch.full_like(t, -0.74)], 1)
    along_x = torch.stack([t, torch.full_like(t, 3.1), torch.full_like(t, 0.0)], 1)
    diagonal = torch.stack([t * 0.7, t * 0.7, torch.full_like(t, 0.0)], 1)
    assert wall_angle(torch.cat([floor, along_x]), GRID) == pytest.approx(0.0, abs=1e-9)
    assert wall_angle(torch.cat([floor, diagonal]), GRID) == pytest.approx(-math.pi / 4)
