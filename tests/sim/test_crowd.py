"""The crowd: nobody inside obstacles, literature speeds, stops, visits, seats, groups, waves."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely

from egonemo.sim.behaviour import weidmann_speed_ratio
from egonemo.sim.crowd import (
    DWELL,
    FIXED_TRAFFIC,
    PAUSE,
    SIT,
    STAND,
    WALK,
    ActivityConfig,
    BurstConfig,
    Crowd,
    CrowdConfig,
    TrafficConfig,
    draw_direction,
    draw_style,
)
from egonemo.sim.layouts import FAMILIES, Entrance, Layout, make_layout
from egonemo.sim.navigation import build_grid, footprint_mask
from egonemo.sim.robot import RobotConfig, plan_robot
from egonemo.sim.routes import WALL_SPOT

DT = 1.0 / 15.0
FAR = np.array([1e4, 1e4])
#: columns of a recording: step, x, y, vx, vy, mode, track id, walking group (−1: alone)
STEP, X, Y, VX, VY, MODE, TRACK, GROUP = range(8)


def _crowd(layout: Layout, cfg: CrowdConfig, seed: int = 0) -> Crowd:
    grid = build_grid(layout, cfg.body_radius_m, cfg.grid_resolution_m)
    style = draw_style(layout, cfg, np.random.default_rng(100))
    return Crowd(layout, grid, cfg, style, np.random.default_rng(seed))


def _record(crowd: Crowd, steps: int, robot_xy: np.ndarray = FAR) -> np.ndarray:
    """(rows, 8) of everyone at every step (see STEP … GROUP)."""
    rows = []
    for t in range(steps):
        crowd.step(DT, robot_xy, np.zeros(2))
        idx = np.flatnonzero(crowd.active)
        rows.append(
            np.column_stack(
                [
                    np.full(idx.size, t),
                    crowd.pos[idx],
                    crowd.vel[idx],
                    crowd.mode[idx],
                    crowd.track_id[idx],
                    crowd.group[idx],
                ]
            )
        )
    return np.concatenate(rows)


def _run(
    layout: Layout,
    steps: int,
    density: float = 0.06,
    seed: int = 0,
    max_walkers: int = 160,
    activities: ActivityConfig | None = None,
    traffic: TrafficConfig = FIXED_TRAFFIC,
) -> np.ndarray:
    cfg = CrowdConfig(
        density_range_per_m2=(density, density),
        max_walkers=max_walkers,
        warmup_s=0.0,
        activities=activities or ActivityConfig(),
        keep_side="right",
        style_noise=0.15,
        traffic=traffic,
    )
    return _record(_crowd(layout, cfg, seed), steps)


def _speed(rows: np.ndarray) -> np.ndarray:
    return np.hypot(rows[:, VX], rows[:, VY])


def _room(
    lx: float, ly: float, entrances: list[Entrance], family: str = "test", indoor: bool = True
) -> Layout:
    """An empty rectangular place (no primitives: the region alone bounds the floor)."""
    return Layout(
        family=family,
        variant="test",
        region=shapely.box(-lx / 2, -ly / 2, lx / 2, ly / 2),
        boxes=np.zeros((0, 7)),
        box_kinds=(),
        cylinders=np.zeros((0, 5)),
        cylinder_kinds=(),
        entrances=tuple(entrances),
        attractors=(),
        ceiling_z=3.0 if indoor else math.inf,
    )


def _corridor(length: float = 30.0, width: float = 4.0, indoor: bool = True) -> Layout:
    return _room(
        length,
        width,
        [
            Entrance((-length / 2, 0.0), 0.0, width, "corridor_end"),
            Entrance((length / 2, 0.0), math.pi, width, "corridor_end"),
        ],
        "corridor",
        indoor,
    )


@pytest.mark.parametrize("family", list(FAMILIES))
def test_nobody_walks_inside_obstacles_or_outside_the_region(family: str) -> None:
    layout = make_layout(family, np.random.default_rng(4))
    rows = _run(layout, steps=300)
    upright = rows[rows[:, MODE] != SIT]  # seated people sit on chairs and benches by design
    boxes, cylinders = layout.blocking()
    # a body centre keeps at least 10 cm from every obstacle (the grid inflates by 30 cm)
    inside = footprint_mask(upright[:, X], upright[:, Y], boxes, cylinders, margin_m=0.1)
    assert not inside.any(), f"{inside.sum()} samples inside obstacles"
    assert shapely.contains_xy(layout.region, upright[:, X], upright[:, Y]).all()
    assert np.count_nonzero(rows[:, MODE] == WALK) > 100


def test_weidmann_fundamental_diagram_known_values() -> None:
    # v/v0 = 1 - exp(-1.913 (1/rho - 1/5.4)), worked out by hand
    ratio = weidmann_speed_ratio(np.array([0.1, 0.5, 1.0, 2.0, 5.4]))
    expected = [1.0 - math.exp(-1.913 * (1 / r - 1 / 5.4)) for r in (0.1, 0.5, 1.0, 2.0)] + [0.0]
    np.testing.assert_allclose(ratio, expected, atol=1e-12)
    np.testing.assert_allclose(ratio[[1, 2, 3]], [0.9689, 0.7896, 0.4524], atol=1e-4)
    assert np.all(np.diff(ratio) < 0)


def test_walking_speeds_follow_the_literature() -> None:
    """Outdoors people walk near the free speed of 1.34 m/s (Weidmann 1993), a little less in
    groups, bends and crowds; indoors slower."""
    inside, outside = [], []
    for family in ("corridor", "lobby", "building", "plaza", "sidewalk", "crossing"):
        layout = make_layout(family, np.random.default_rng(1))
        rows = _run(layout, steps=300, density=0.08, seed=1)
        walking = rows[(rows[:, MODE] == WALK) & (_speed(rows) >= 0.3)]
        (inside if layout.indoor else outside).append(_speed(walking))
    med_in = float(np.median(np.concatenate(inside)))
    med_out = float(np.median(np.concatenate(outside)))
    assert 0.95 <= med_in <= 1.2
    assert 1.1 <= med_out <= 1.35
    assert med_in < med_out - 0.05
    speeds = np.concatenate(inside + outside)
    assert np.percentile(speeds, 95) < 1.9  # nobody sprints
    assert 0.15 < np.std(speeds) < 0.4  # people differ (Weidmann: σ ≈ 0.26 m/s)


def test_speed_falls_with_density() -> None:
    corridor = _corridor(length=24.0, width=3.0)
    medians = []
    for density in (0.02, 0.6):
        rows = _run(corridor, steps=300, density=density, max_walkers=200)
        walking = rows[rows[:, MODE] == WALK]
        medians.append(float(np.median(_speed(walking))))
    assert medians[1] < 0.85 * medians[0]


def test_static_people_stay_put() -> None:
    """Standing groups and seated people (once seated) do not move."""
    act = ActivityConfig(standing_groups_per_100m2_range=(2.0, 2.0))
    for family, mode in (("lobby", STAND), ("cafe", SIT)):
        rows = _run(make_layout(family, np.random.default_rng(2)), steps=90, activities=act)
        static = rows[(rows[:, MODE] == mode) & (_speed(rows) == 0.0)]
        assert len(static) > 0
        for track in np.unique(static[:, TRACK]):
            xy = static[static[:, TRACK] == track][:, [X, Y]]
            np.testing.assert_allclose(xy, np.broadcast_to(xy[0], xy.shape), atol=1e-9)
        if mode == STAND:
            assert np.all(rows[rows[:, MODE] == STAND][:, [VX, VY]] == 0.0)


def test_seated_people_arrive_and_leave() -> None:
    layout = make_layout("cafe", np.random.default_rng(3))
    rows = _run(layout, steps=900, density=0.1)
    sat_down = got_up = 0
    for track in np.unique(rows[:, TRACK]):
        modes = rows[rows[:, TRACK] == track][:, MODE]
        changes = list(itertools.pairwise(modes))
        sat_down += any(a == WALK and b == SIT for a, b in changes)
        got_up += any(a == SIT and b == WALK for a, b in changes)
    assert sat_down >= 2
    assert got_up >= 2


def test_visitors_stay_at_spots_and_some_wait_by_walls() -> None:
    layout = make_layout("lobby", np.random.default_rng(3))
    cfg = CrowdConfig(density_range_per_m2=(0.08, 0.08), warmup_s=0.0)
    crowd = _crowd(layout, cfg)
    rows = _record(crowd, 450)
    dwell = rows[rows[:, MODE] == DWELL]
    assert len(dwell) > 0
    assert np.all(dwell[:, [VX, VY]] == 0.0)
    wall = [s for s in crowd.goals.spots if s.kind == WALL_SPOT]
    assert wall, "the crowd finds spots to wait along walls"
    clearance = crowd.grid.sample(crowd.grid.clearance_m, np.array([s.xy for s in wall]))
    assert np.all(clearance <= 0.25)  # right beside a wall or an obstacle


def test_short_stops_happen_and_halt_the_walker() -> None:
    corridor = _corridor(length=40.0)
    act = ActivityConfig(pause_rate_per_min=6.0, group_share=0.0)
    rows = _run(corridor, steps=600, density=0.05, activities=act)
    paused = rows[rows[:, MODE] == PAUSE]
    assert len(np.unique(paused[:, TRACK])) >= 2
    # within a stop people come to a halt: most stop samples are nearly still
    assert np.median(_speed(paused)) < 0.3


def test_walking_groups_stay_together_abreast_and_are_slower() -> None:
    layout = make_layout("plaza", np.random.default_rng(2))
    act = ActivityConfig(group_share=0.6, standing_groups_per_100m2_range=(0.0, 0.0))
    rows = _run(layout, steps=450, density=0.02, activities=act)
    walking = rows[(rows[:, MODE] == WALK) & (_speed(rows) > 0.5)]
    pairs = walking[walking[:, GROUP] >= 0]
    spread, across = [], []
    for (_, _), m in _by(pairs, STEP, GROUP):
        if len(m) != 2:
            continue
        spread.append(float(np.hypot(*(m[1, [X, Y]] - m[0, [X, Y]]))))
        heading = m[:, [VX, VY]].sum(axis=0)
        link = m[1, [X, Y]] - m[0, [X, Y]]
        across.append(abs(link @ heading) / (np.linalg.norm(link) * np.linalg.norm(heading)))
    assert len(spread) > 300
    assert 0.5 < np.median(spread) < 1.3  # pairs keep about 0.8 m apart
    assert np.median(across) < 0.5  # side by side rather than one behind the other
    singles = walking[walking[:, GROUP] < 0]
    assert np.median(_speed(pairs)) < np.median(_speed(singles))


def _by(rows: np.ndarray, *cols: int) -> list[tuple[tuple[float, ...], np.ndarray]]:
    """Rows grouped by the values of ``cols``."""
    keys, inverse = np.unique(rows[:, cols], axis=0, return_inverse=True)
    return [(tuple(k), rows[inverse.reshape(-1) == i]) for i, k in enumerate(keys)]


def test_a_wave_comes_through_a_main_door() -> None:
    door = Entrance((0.0, -8.0), math.pi / 2, 3.0, "main_door")
    hall = _room(20.0, 16.0, [door, Entrance((-10.0, 4.0), 0.0, 1.2, "side_door")])
    bursts = BurstConfig(main_door_prob=1.0, size_range=(30, 30), start_range_s=(5.0, 5.0))
    cfg = CrowdConfig(density_range_per_m2=(0.005, 0.005), warmup_s=0.0, bursts=bursts)
    crowd = _crowd(hall, cfg)
    assert crowd.burst is not None and crowd.burst.entrance == 0
    first_seen: dict[int, float] = {}
    peak = 0.0
    for _ in range(30 * 15):
        crowd.step(DT, FAR, np.zeros(2))
        for track in crowd.track_id[crowd.active].tolist():
            first_seen.setdefault(track, crowd.time_s)
        near = np.hypot(*(crowd.pos[crowd.active] - np.array([0.0, -8.0])).T) < 3.0
        peak = max(peak, np.count_nonzero(near) / (0.5 * math.pi * 3.0**2))
    arrivals = np.array(sorted(first_seen.values()))
    in_wave = np.count_nonzero((arrivals >= 5.0) & (arrivals <= 15.0))
    assert in_wave >= 25  # 30 people within ten seconds, at most 1.3 per metre and second
    assert peak >= 0.5  # people per m² in the half disc inside the door


def test_a_lecture_ends() -> None:
    layout = make_layout("classroom", np.random.default_rng(0))
    bursts = BurstConfig(lecture_prob=1.0, exodus_prob=1.0, start_range_s=(5.0, 5.0))
    act = ActivityConfig(lecture_seated_fraction_range=(0.9, 0.9))
    cfg = CrowdConfig(warmup_s=0.0, bursts=bursts, activities=act, traffic=FIXED_TRAFFIC)
    crowd = _crowd(layout, cfg)
    assert crowd.burst is not None and crowd.burst.entrance == -1
    seated = [np.count_nonzero(crowd.active & (crowd.mode == SIT))]
    for _ in range(45 * 15):
        crowd.step(DT, FAR, np.zeros(2))
        seated.append(np.count_nonzero(crowd.active & (crowd.mode == SIT)))
    at_start, after = seated[0], seated[-1]
    assert at_start >= 10
    assert after <= 0.45 * at_start  # most got up and left within 30 s of the end


def test_busy_scenes_are_dense() -> None:
    layout = make_layout("plaza", np.random.default_rng(0))
    rows = _run(layout, steps=150, density=0.3, max_walkers=300)
    last = rows[rows[:, STEP] == 149]
    in_crop = (np.abs(last[:, X]) < 10.0) & (np.abs(last[:, Y]) < 10.0)
    assert np.count_nonzero(in_crop & (_speed(last) >= 0.3)) >= 20


def test_same_seed_same_crowd() -> None:
    layout = make_layout("lobby", np.random.default_rng(5))
    a = _run(layout, steps=120, seed=7)
    b = _run(layout, steps=120, seed=7)
    np.testing.assert_array_equal(a, b)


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


def test_people_keep_away_from_the_robot() -> None:
    corridor = _corridor(length=30.0, width=4.0)
    cfg = CrowdConfig(density_range_per_m2=(0.1, 0.1), warmup_s=0.0)
    robot = np.array([0.0, 0.0])
    rows = _record(_crowd(corridor, cfg), 450, robot)
    closest = np.hypot(rows[:, X], rows[:, Y])
    assert len(rows) > 1000
    assert closest.min() > 0.45  # robot 0.45 m + body 0.25 m apart, squeezed to 0.45 at most


def test_direction_of_traffic_tilts_arrivals_against_departures() -> None:
    """Per recording, entrance e's share of arrivals × exp(z_e), of departures × exp(−z_e):
    by hand from the drawn tilt; a fixed direction and no tilt draw no number at all."""
    layout = make_layout("corridor", np.random.default_rng(1))
    cfg = CrowdConfig(traffic=TrafficConfig(direction_tilt_sigma=0.5))
    crowd = _crowd(layout, cfg, seed=4)
    w = crowd.style.entrance_weights
    # arrivals ∝ w e^z and departures ∝ w e^−z, so arrivals × departures ∝ w²
    product = crowd.arrival_weights * crowd.exit_weights / w**2
    np.testing.assert_allclose(product, product[0], rtol=1e-9)
    z = 0.5 * np.log(crowd.arrival_weights / crowd.exit_weights)
    z -= z.mean()
    assert np.ptp(z) > 0.05  # a tilt was drawn
    assert crowd.direction in ("entering", "leaving", "both")
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert draw_direction(3, FIXED_TRAFFIC, rng) == ("both", pytest.approx(np.zeros(3)))
    assert rng.bit_generator.state == state


def test_a_room_being_left_empties_and_one_being_entered_fills() -> None:
    """Over the same 40 s of a café, a recording drawn as ``leaving`` starts with more people
    seated and ends with fewer than one drawn as ``entering`` (mean over three seeds)."""
    layout = make_layout("cafe", np.random.default_rng(3))
    change = {}
    for direction, weights in (("entering", (1.0, 0.0, 0.0)), ("leaving", (0.0, 1.0, 0.0))):
        deltas = []
        for seed in range(3):
            traffic = TrafficConfig(direction_weights=weights, shuttle_share_range=(0.0, 0.0))
            cfg = CrowdConfig(warmup_s=0.0, traffic=traffic)
            crowd = _crowd(layout, cfg, seed)
            assert crowd.direction == direction
            start = np.count_nonzero(crowd.active & (crowd.mode == SIT))
            for _ in range(40 * 15):
                crowd.step(DT, FAR, np.zeros(2))
            deltas.append(np.count_nonzero(crowd.active & (crowd.mode == SIT)) - start)
        change[direction] = float(np.mean(deltas))
    assert change["leaving"] < 0 < change["entering"], change


def test_people_walk_between_the_spots_of_a_lab_and_back() -> None:
    """With a shuttle share of 1, who leaves a spot in a lab walks to another spot of it
    (half of them back to the one before); with 0, nobody does."""
    layout = make_layout("lab", np.random.default_rng(2))
    trips = {}
    for share in (0.0, 1.0):
        traffic = TrafficConfig(
            shuttle_share_range=(share, share), direction_weights=(0.0, 0.0, 1.0)
        )
        crowd = _crowd(layout, CrowdConfig(warmup_s=0.0, traffic=traffic), seed=1)
        assert crowd.style.shuttle_share == share
        legs = 0
        for _ in range(45 * 15):
            crowd.step(DT, FAR, np.zeros(2))
            legs = max(legs, int(np.count_nonzero(crowd.active & crowd.shuttling)))
        trips[share] = legs
    assert trips[0.0] == 0 and trips[1.0] >= 3, trips
