"""Traffic conventions: lanes, sidesteps, who follows them, and flows that recordings agree on."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from egonemo.sim.crowd import (
    FIXED_TRAFFIC,
    WALK,
    ActivityConfig,
    Crowd,
    CrowdConfig,
    TrafficConfig,
    draw_style,
)
from egonemo.sim.layouts import Entrance, Layout, make_layout
from egonemo.sim.navigation import build_grid

DT = 1.0 / 15.0
FAR = np.array([1e4, 1e4])


def _corridor(length: float = 30.0, width: float = 4.0) -> Layout:
    """A straight corridor along x with open ends: two-way traffic only."""
    return Layout(
        family="corridor",
        variant="test",
        region=shapely.box(-length / 2, -width / 2, length / 2, width / 2),
        boxes=np.zeros((0, 7)),
        box_kinds=(),
        cylinders=np.zeros((0, 5)),
        cylinder_kinds=(),
        entrances=(
            Entrance((-length / 2, 0.0), 0.0, width, "corridor_end"),
            Entrance((length / 2, 0.0), math.pi, width, "corridor_end"),
        ),
        attractors=(),
        ceiling_z=3.0,
    )


def _crowd(layout: Layout, cfg: CrowdConfig, seed: int, style_seed: int = 0) -> Crowd:
    grid = build_grid(layout, cfg.body_radius_m, cfg.grid_resolution_m)
    style = draw_style(layout, cfg, np.random.default_rng(style_seed))
    return Crowd(layout, grid, cfg, style, np.random.default_rng(seed))


def _moving(crowd: Crowd, steps: int) -> np.ndarray:
    """(rows, 4) x, y, vx, vy of walkers moving at 0.3 m/s or more, every step."""
    rows = []
    for _ in range(steps):
        crowd.step(DT, FAR, np.zeros(2))
        idx = np.flatnonzero(crowd.active & (crowd.mode == WALK))
        rows.append(np.column_stack([crowd.pos[idx], crowd.vel[idx]]))
    out = np.concatenate(rows)
    return out[np.hypot(out[:, 2], out[:, 3]) >= 0.3]


@pytest.mark.parametrize(
    ("keep_side", "east_on_south"),
    [("right", 1.0), ("left", 0.0), ("none", 0.5)],
    ids=["right", "left", "none"],
)
def test_lanes_form_in_a_two_way_corridor(keep_side: str, east_on_south: float) -> None:
    """Keeping right, people going +x walk on the −y half and people going −x on the +y
    half; keeping left the opposite. Without a convention lanes may still form by chance
    (people fall in behind others), but on neither side by preference."""
    cfg = CrowdConfig(
        density_range_per_m2=(0.06, 0.06),
        keep_side=keep_side,  # type: ignore[arg-type]
        warmup_s=0.0,
        activities=ActivityConfig(group_share=0.0, pause_rate_per_min=0.0),
        traffic=FIXED_TRAFFIC,
    )
    shares = []
    for seed in range(4):
        moving = _moving(_crowd(_corridor(), cfg, seed=seed), 450)
        along = moving[np.abs(moving[:, 2]) > 0.5]
        east, west = along[along[:, 2] > 0], along[along[:, 2] < 0]
        assert len(east) > 100 and len(west) > 100  # enough of each direction to judge
        shares += [np.mean(east[:, 1] < 0), np.mean(west[:, 1] >= 0)]
    if keep_side == "none":
        assert np.mean(shares) == pytest.approx(0.5, abs=0.15)
    else:  # every run keeps its side; a run may have a stretch of disorder, the mean hardly
        np.testing.assert_allclose(shares, east_on_south, atol=0.2)
        assert np.mean(shares) == pytest.approx(east_on_south, abs=0.08)


@pytest.mark.parametrize(
    ("keep_side", "sign"), [("right", 1.0), ("left", -1.0)], ids=["right", "left"]
)
def test_oncoming_walkers_pass_on_their_keep_side(keep_side: str, sign: float) -> None:
    """Two walkers meet head-on in a hall too wide for lanes; each steps to its keep side."""
    hall = _corridor(length=30.0, width=16.0)
    cfg = CrowdConfig(
        min_walkers=0,
        max_walkers=0,
        keep_side=keep_side,  # type: ignore[arg-type]
        warmup_s=0.0,
        style_noise=0.0,
        traffic=FIXED_TRAFFIC,
        activities=ActivityConfig(
            seated_fraction_range=(0.0, 0.0),
            spot_fraction_range=(0.0, 0.0),
            standing_groups_per_100m2_range=(0.0, 0.0),
            pause_rate_per_min=0.0,
        ),
    )
    crowd = _crowd(hall, cfg, seed=0)
    crowd.cfg = cfg
    east = crowd.add_walker(np.array([-5.0, 0.0]), 1, 1.3)
    west = crowd.add_walker(np.array([5.0, 0.0]), 0, 1.3)
    crowd.wander[:] = 0.0
    best, at_closest = math.inf, (0.0, 0.0)
    for _ in range(120):
        crowd.step(DT, FAR, np.zeros(2))
        pos = {int(t): crowd.pos[i] for i, t in enumerate(crowd.track_id) if crowd.active[i]}
        a, b = pos[east], pos[west]
        if abs(a[0] - b[0]) < best:
            best, at_closest = abs(a[0] - b[0]), (float(a[1]), float(b[1]))
    # keeping right an eastbound walker is on −y, the westbound one on +y
    assert sign * at_closest[0] < -0.2
    assert sign * at_closest[1] > 0.2
    assert abs(at_closest[0] - at_closest[1]) > 0.6


def _cell_mean_velocity(
    moving: np.ndarray, cell_m: float = 1.0
) -> dict[tuple[int, int], np.ndarray]:
    keys = np.floor(moving[:, :2] / cell_m).astype(np.int64)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    count = np.bincount(inverse)
    vx = np.bincount(inverse, moving[:, 2]) / count
    vy = np.bincount(inverse, moving[:, 3]) / count
    return {(int(k[0]), int(k[1])): np.array([vx[i], vy[i]]) for i, k in enumerate(uniq)}


def _weighted_cosine(
    a: dict[tuple[int, int], np.ndarray], b: dict[tuple[int, int], np.ndarray]
) -> float:
    shared = sorted(a.keys() & b.keys())
    num = sum(float(a[k] @ b[k]) for k in shared)
    den = sum(float(np.linalg.norm(a[k]) * np.linalg.norm(b[k])) for k in shared)
    return num / den


def test_weighted_cosine_by_hand() -> None:
    a = {(0, 0): np.array([1.0, 0.0]), (1, 0): np.array([0.0, 2.0]), (5, 5): np.array([1.0, 1.0])}
    b = {(0, 0): np.array([1.0, 0.0]), (1, 0): np.array([0.0, -1.0])}
    assert _weighted_cosine(a, b) == pytest.approx((1.0 - 2.0) / (1.0 + 2.0))


@pytest.mark.slow
@pytest.mark.parametrize("family", ["corridor", "junction", "sidewalk", "crossing"])
def test_in_world_v2_two_places_built_alike_agree_on_which_way_people_walk(family: str) -> None:
    """World v2 (one convention everywhere, followed by all): per 1 m cell, the mean velocity
    of moving people in two 60 s recordings of one layout: weighted cosine
    Σ m1·m2 / Σ |m1||m2| ≥ 0.8, averaged over three layouts. The two recordings even draw
    their destination weights apart (two places built alike), so what they agree on comes from
    the layout and the convention, not from a per-place draw: a convention learnt as a fact."""
    cfg = CrowdConfig(
        density_range_per_m2=(0.1, 0.1), keep_side="right", style_noise=0.15, traffic=FIXED_TRAFFIC
    )
    agreement = []
    for place in range(3):
        layout = make_layout(family, np.random.default_rng(place))
        fields = []
        for recording in range(2):
            seed, style_seed = 10 * place + recording, 100 * recording + place
            crowd = _crowd(layout, cfg, seed=seed, style_seed=style_seed)
            for _ in range(round(cfg.warmup_s / DT)):
                crowd.step(DT, FAR, np.zeros(2))
            fields.append(_cell_mean_velocity(_moving(crowd, 900)))
        agreement.append(_weighted_cosine(*fields))
    assert np.mean(agreement) >= 0.8, agreement
    assert min(agreement) >= 0.6, agreement


def _cell_mean_axis(moving: np.ndarray, cell_m: float = 1.0) -> dict[tuple[int, int], np.ndarray]:
    """Per cell, the mean of (cos 2θ, sin 2θ) × speed: the axis of motion, blind to its sense."""
    theta = np.arctan2(moving[:, 3], moving[:, 2])
    speed = np.hypot(moving[:, 2], moving[:, 3])
    doubled = np.column_stack([moving[:, :2], speed * np.cos(2 * theta), speed * np.sin(2 * theta)])
    return _cell_mean_velocity(doubled, cell_m)


@pytest.mark.slow
@pytest.mark.parametrize("family", ["corridor", "sidewalk"])
def test_in_world_v3_places_built_alike_agree_on_the_axis_not_the_sense(family: str) -> None:
    """World v3 draws per place what a scan cannot show (convention, compliance, popularity,
    direction of traffic). Two places built alike still agree on the **axis** of motion per
    cell (the layout sets it: weighted cosine of the doubled-angle fields ≥ 0.7 on average),
    but not on its **sense** as v2's did (≥ 0.8): sense comes from the draws."""
    cfg = CrowdConfig(density_range_per_m2=(0.1, 0.1))
    axis, sense = [], []
    for place in range(3):
        layout = make_layout(family, np.random.default_rng(place))
        moving = []
        for recording in range(2):
            seed, style_seed = 10 * place + recording, 100 * recording + place + 7
            crowd = _crowd(layout, cfg, seed=seed, style_seed=style_seed)
            for _ in range(round(cfg.warmup_s / DT)):
                crowd.step(DT, FAR, np.zeros(2))
            moving.append(_moving(crowd, 600))
        axis.append(_weighted_cosine(*(_cell_mean_axis(m) for m in moving)))
        sense.append(_weighted_cosine(*(_cell_mean_velocity(m) for m in moving)))
    assert np.mean(axis) >= 0.7, axis
    assert np.mean(sense) < 0.6, sense


def test_a_share_of_the_people_follow_the_convention() -> None:
    """Walkers alone follow the place's convention with its compliance; groups of n with
    0.1 more per extra member (at most 0.95), all members alike: counted over many arrivals,
    within four binomial standard deviations."""
    cfg = CrowdConfig(
        density_range_per_m2=(0.02, 0.02),
        keep_side="left",
        traffic=TrafficConfig(compliance_range=(0.6, 0.6)),
    )
    crowd = _crowd(_corridor(), cfg, seed=3)
    assert crowd.style.compliance == 0.6 and crowd.keep_sign == -1.0
    alone = []
    for _ in range(2000):
        crowd._assign_keep([0])
        alone.append(crowd.keep[0])
    alone_arr = np.array(alone)
    assert set(np.unique(alone_arr)) <= {0.0, -1.0}
    n = alone_arr.size
    assert abs(np.mean(alone_arr == -1.0) - 0.6) < 4 * math.sqrt(0.6 * 0.4 / n)
    trio = []
    for _ in range(2000):
        crowd._assign_keep([0, 1, 2])
        assert crowd.keep[0] == crowd.keep[1] == crowd.keep[2]
        trio.append(crowd.keep[0] == -1.0)
    assert abs(np.mean(trio) - 0.8) < 4 * math.sqrt(0.8 * 0.2 / 2000)


def test_walkers_who_ignore_the_convention_get_no_lane() -> None:
    """Half the walkers of a keep-right corridor follow it: those keep their lanes, the others
    walk on either half alike; so the share on the keep-right side lies between none (0.5)
    and full (~1) and the followers' share is the full one."""
    cfg = CrowdConfig(
        density_range_per_m2=(0.06, 0.06),
        keep_side="right",
        warmup_s=0.0,
        activities=ActivityConfig(group_share=0.0, pause_rate_per_min=0.0),
        traffic=TrafficConfig(
            compliance_range=(0.5, 0.5),
            direction_weights=(0.0, 0.0, 1.0),
            direction_tilt_sigma=0.0,
        ),
    )
    follow, ignore = [], []
    for seed in range(3):
        crowd = _crowd(_corridor(), cfg, seed=seed)
        for _ in range(450):
            crowd.step(DT, FAR, np.zeros(2))
            idx = np.flatnonzero(crowd.active & (crowd.mode == WALK))
            vx, y = crowd.vel[idx, 0], crowd.pos[idx, 1]
            right = np.where(vx > 0.5, y < 0, np.where(vx < -0.5, y >= 0, np.nan))
            ok = ~np.isnan(right)
            follow += list(right[ok & (crowd.keep[idx] != 0)])
            ignore += list(right[ok & (crowd.keep[idx] == 0)])
    assert len(follow) > 2000 and len(ignore) > 2000
    assert np.mean(follow) > 0.85
    assert np.mean(ignore) == pytest.approx(0.5, abs=0.15)
