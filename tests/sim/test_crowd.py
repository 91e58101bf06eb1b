"""The crowd: nobody inside obstacles, realistic speeds, flows shaped by the layout."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import shapely

from egonemo.sim.crowd import DWELL, SIT, STAND, WALK, Crowd, CrowdConfig, LocationStyle
from egonemo.sim.layouts import FAMILIES, Layout, corridor, junction, make_layout
from egonemo.sim.navigation import build_grid, footprint_mask
from egonemo.sim.robot import RobotConfig, plan_robot

DT = 1.0 / 15.0
FAR = np.array([1e4, 1e4])


def _run(
    layout: Layout, steps: int, right_hand: float = 0.3, walkers: int = 30, seed: int = 0
) -> np.ndarray:
    """(rows, 6): x, y, vx, vy, mode, track id of everyone at every step."""
    cfg = CrowdConfig(density_range_per_m2=(0.08, 0.08), max_walkers=walkers, warmup_s=0.0)
    grid = build_grid(layout, cfg.body_radius_m, cfg.grid_resolution_m)
    weights = np.full(len(layout.entrances), 1.0 / len(layout.entrances))
    crowd = Crowd(
        layout, grid, cfg, LocationStyle(weights, right_hand, 0.2), np.random.default_rng(seed)
    )
    rows = []
    for _ in range(steps):
        crowd.step(DT, FAR, np.zeros(2))
        f = crowd.frame()
        rows.append(np.column_stack([f.xy, f.velocity, f.mode, f.track_id]))
    return np.concatenate(rows)


def _first(maker: Callable[[np.random.Generator], Layout], variant: str) -> Layout:
    for seed in range(50):
        layout = maker(np.random.default_rng(seed))
        if layout.variant == variant:
            return layout
    raise AssertionError(variant)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_nobody_walks_inside_obstacles_or_outside_the_region(family: str) -> None:
    layout = make_layout(family, np.random.default_rng(4))
    rows = _run(layout, steps=300)
    upright = rows[rows[:, 4] != SIT]  # seated people sit on chairs and benches by design
    boxes, cylinders = layout.blocking()
    # a body centre keeps at least 10 cm from every obstacle (the grid inflates by 30 cm)
    inside = footprint_mask(upright[:, 0], upright[:, 1], boxes, cylinders, margin_m=0.1)
    assert not inside.any(), f"{inside.sum()} samples inside obstacles"
    assert shapely.contains_xy(layout.region, upright[:, 0], upright[:, 1]).all()
    walking = rows[rows[:, 4] == WALK]
    assert len(walking) > 100


def test_walkers_median_speed_is_realistic() -> None:
    speeds = []
    for family in FAMILIES:
        rows = _run(make_layout(family, np.random.default_rng(1)), steps=200)
        walking = rows[rows[:, 4] == WALK]
        speeds.append(np.hypot(walking[:, 2], walking[:, 3]))
    median = float(np.median(np.concatenate(speeds)))
    assert 1.0 <= median <= 1.6


def test_static_people_do_not_move() -> None:
    layout = make_layout("cafe", np.random.default_rng(2))
    rows = _run(layout, steps=60)
    static = rows[np.isin(rows[:, 4], (SIT, STAND))]
    assert len(static) > 0
    for track in np.unique(static[:, 5]):
        xy = static[static[:, 5] == track, :2]
        np.testing.assert_array_equal(xy, np.broadcast_to(xy[0], xy.shape))
    assert np.all(static[:, 2:4] == 0.0)


def test_flows_follow_the_layout() -> None:
    """Along a straight corridor people walk along x; in a junction's upper arm along y."""
    straight = _first(corridor, "straight")
    rows = _run(straight, steps=300)
    w = rows[rows[:, 4] == WALK]
    speed = np.hypot(w[:, 2], w[:, 3])
    moving = w[speed > 0.5]
    heading = np.arctan2(moving[:, 3], moving[:, 2])
    assert np.median(np.abs(np.cos(heading))) > 0.9

    t_junction = _first(junction, "T")
    rows = _run(t_junction, steps=300)
    w = rows[(rows[:, 4] == WALK) & (np.hypot(rows[:, 2], rows[:, 3]) > 0.5)]
    arm_start = 0.5 * (t_junction.entrances[0].width_m) + 1.5
    in_arm = w[w[:, 1] > arm_start]
    assert len(in_arm) > 50
    heading = np.arctan2(in_arm[:, 3], in_arm[:, 2])
    assert np.median(np.abs(np.sin(heading))) > 0.9
    # and the two places differ in mean heading direction (axial vs vertical)
    assert abs(np.mean(np.abs(np.sin(heading))) - 0.0) > 0.7


@pytest.mark.parametrize(("right_hand", "passes_right"), [(0.8, True), (0.0, None)])
def test_right_hand_tendency_makes_oncoming_walkers_pass_on_their_right(
    right_hand: float, passes_right: bool | None
) -> None:
    """Two walkers meet head-on on the corridor's axis; each steps to its own right."""
    straight = _first(corridor, "straight")
    cfg = CrowdConfig(
        min_walkers=0,
        max_walkers=0,
        noise_mps2=0.0,
        warmup_s=0.0,
        seated_fraction_range=(0.0, 0.0),
        groups_per_100m2_range=(0.0, 0.0),
    )
    grid = build_grid(straight, cfg.body_radius_m)
    weights = np.full(len(straight.entrances), 1.0 / len(straight.entrances))
    crowd = Crowd(
        straight, grid, cfg, LocationStyle(weights, right_hand, 0.0), np.random.default_rng(0)
    )
    west_end = int(np.argmin([e.centre_xy[0] for e in straight.entrances]))
    east_end = int(np.argmax([e.centre_xy[0] for e in straight.entrances]))
    # y slightly off-axis so the unbiased model has a side to choose, the same for both
    eastbound = crowd.add_walker(np.array([-5.0, 0.01]), east_end, 1.3)
    westbound = crowd.add_walker(np.array([5.0, 0.01]), west_end, 1.3)
    closest_y: dict[int, float] = {}
    best = math.inf
    for _ in range(120):
        crowd.step(DT, FAR, np.zeros(2))
        f = crowd.frame()
        a, b = f.xy[f.track_id == eastbound][0], f.xy[f.track_id == westbound][0]
        if abs(a[0] - b[0]) < best:
            best = abs(a[0] - b[0])
            closest_y = {eastbound: float(a[1]), westbound: float(b[1])}
    if passes_right:
        assert closest_y[eastbound] < -0.1  # the right of an eastbound walker is -y
        assert closest_y[westbound] > 0.1
    else:  # without the bias the pair stays symmetric: they part evenly, not by side
        assert abs(closest_y[eastbound] + closest_y[westbound] - 0.02) < 0.05


@pytest.mark.parametrize("family", ["corridor", "lobby", "plaza"])
def test_driving_robot_keeps_clear_of_obstacles(family: str) -> None:
    layout = make_layout(family, np.random.default_rng(0))
    grid = build_grid(layout, 0.25)
    cfg = RobotConfig(stationary_prob=0.0, speed_range_mps=(0.8, 0.8))
    poses = plan_robot(grid, cfg, 600, DT, np.random.default_rng(1))
    boxes, cylinders = layout.blocking()
    assert not footprint_mask(poses[:, 0], poses[:, 1], boxes, cylinders, 0.5).any()
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T) / DT
    assert step.max() <= 0.8 + 1e-9
    assert np.hypot(*(poses[-1, :2] - poses[0, :2])) > 1.0 or step.mean() > 0.3


def test_stationary_robot_keeps_its_pose() -> None:
    layout = make_layout("cafe", np.random.default_rng(0))
    grid = build_grid(layout, 0.25)
    poses = plan_robot(grid, RobotConfig(stationary_prob=1.0), 50, DT, np.random.default_rng(0))
    np.testing.assert_array_equal(poses, np.broadcast_to(poses[0], poses.shape))
    assert math.isfinite(poses[0, 2])


def test_dwellers_stop_at_attractors() -> None:
    layout = make_layout("cafe", np.random.default_rng(3))
    rows = _run(layout, steps=400, walkers=20)
    dwell = rows[rows[:, 4] == DWELL]
    assert len(dwell) > 0
    assert np.all(dwell[:, 2:4] == 0.0)


def test_walking_groups_stay_together_and_share_an_exit() -> None:
    layout = make_layout("plaza", np.random.default_rng(2))
    cfg = CrowdConfig(
        density_range_per_m2=(0.02, 0.02),
        max_walkers=20,
        warmup_s=0.0,
        walking_group_prob=1.0,
        groups_per_100m2_range=(0.0, 0.0),
    )
    grid = build_grid(layout, cfg.body_radius_m)
    weights = np.full(len(layout.entrances), 1.0 / len(layout.entrances))
    crowd = Crowd(layout, grid, cfg, LocationStyle(weights, 0.3, 0.0), np.random.default_rng(1))
    spread = []
    for _ in range(450):
        crowd.step(DT, FAR, np.zeros(2))
        idx = np.flatnonzero(crowd.active & (crowd.group >= 0) & (crowd.mode == WALK))
        for g in np.unique(crowd.group[idx]):
            members = idx[crowd.group[idx] == g]
            if members.size >= 2:
                assert np.unique(crowd.exit[members]).size == 1
                centre = crowd.pos[members].mean(axis=0)
                spread.extend(np.linalg.norm(crowd.pos[members] - centre, axis=1))
    assert len(spread) > 500
    assert np.median(spread) < 0.8
