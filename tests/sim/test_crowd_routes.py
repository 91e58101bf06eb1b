"""Where people go: weights from width and kind, lawns, openings by the convention, detours."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from egonemo.sim.crowd import CrowdConfig, draw_style
from egonemo.sim.layouts import Attractor, Entrance, Layout
from egonemo.sim.navigation import GRASS_COST, build_grid, flow_field
from egonemo.sim.routes import (
    ACTIVITIES,
    ENTRANCE_KIND_WEIGHT,
    Goals,
    entrance_weight,
    location_style,
    opening_offsets,
    wall_spots,
)


def _place(
    lx: float,
    ly: float,
    entrances: list[Entrance],
    boxes: list[tuple[float, ...]] = (),  # type: ignore[assignment]
    box_kinds: tuple[str, ...] = (),
    attractors: tuple[Attractor, ...] = (),
) -> Layout:
    return Layout(
        family="test",
        variant="test",
        region=shapely.box(-lx / 2, -ly / 2, lx / 2, ly / 2),
        boxes=np.array(boxes, dtype=float).reshape(-1, 7),
        box_kinds=box_kinds,
        cylinders=np.zeros((0, 5)),
        cylinder_kinds=(),
        entrances=tuple(entrances),
        attractors=attractors,
        ceiling_z=3.0,
    )


@pytest.mark.parametrize(
    ("kind", "width_m", "expected"),
    [
        ("main_door", 2.0, 12.0),
        ("corridor_end", 3.0, 6.0),
        ("gate", 1.5, 1.8),
        ("side_door", 1.0, 0.5),
        ("trapdoor", 1.0, 0.5),  # unknown kinds count as side doors
    ],
    ids=["main-door", "corridor-end", "gate", "side-door", "unknown"],
)
def test_entrance_weight_is_kind_times_width(kind: str, width_m: float, expected: float) -> None:
    assert entrance_weight(Entrance((0.0, 0.0), 0.0, width_m, kind)) == pytest.approx(expected)


def test_kinds_are_ordered_as_a_scan_suggests() -> None:
    w = ENTRANCE_KIND_WEIGHT
    assert w["main_door"] > 2 * w["corridor_end"]
    assert w["corridor_end"] > max(w["open_edge"], w["gate"], w["crossing"])
    assert min(w["open_edge"], w["gate"], w["crossing"]) > w["side_door"]


def test_location_weights_follow_the_layout_with_small_noise() -> None:
    entrances = [
        Entrance((-10.0, 0.0), 0.0, 3.0, "main_door"),
        Entrance((10.0, 0.0), math.pi, 3.0, "corridor_end"),
        Entrance((0.0, 5.0), -math.pi / 2, 1.0, "side_door"),
    ]
    place = _place(20.0, 10.0, entrances, attractors=(Attractor("counter", (0.0, 0.0), 0.0),))
    exact = location_style(place, 0.0, np.random.default_rng(0))
    raw = np.array([18.0, 6.0, 0.5])
    np.testing.assert_allclose(exact.entrance_weights, raw / raw.sum())
    np.testing.assert_allclose(exact.attractor_weights, [ACTIVITIES["counter"].weight])
    # two draws (two locations of this layout) differ only by the ±15 % noise
    v2 = CrowdConfig(style_noise=0.15)
    styles = [draw_style(place, v2, np.random.default_rng(s)) for s in range(20)]
    for style in styles:
        ratio = style.entrance_weights / exact.entrance_weights
        assert np.all((ratio > 0.5) & (ratio < 1.8))
        assert style.entrance_weights[0] > style.entrance_weights[1] > style.entrance_weights[2]
    spread = np.std([np.log(s.entrance_weights[0] / s.entrance_weights[1]) for s in styles])
    assert 0.1 < spread < 0.35  # log-normal σ = 0.15 on each: √2 · 0.15 ≈ 0.21


@pytest.mark.parametrize(
    ("keep_sign", "outward", "expected"),
    [
        (1.0, True, (0.2, 1.7)),  # leaving, keep right: the entrance's left (+ along) half
        (1.0, False, (-1.7, -0.2)),  # entering, keep right: the other half
        (-1.0, True, (-1.7, -0.2)),
        (0.0, True, (-1.7, 1.7)),  # no convention: the whole opening
    ],
    ids=["right-out", "right-in", "left-out", "none"],
)
def test_openings_are_used_on_the_keep_side(
    keep_sign: float, outward: bool, expected: tuple[float, float]
) -> None:
    np.testing.assert_allclose(opening_offsets(4.0, keep_sign, outward), expected)
    assert opening_offsets(1.2, keep_sign, outward) == pytest.approx((-0.3, 0.3))  # one file


def test_grass_costs_three_times_paved_floor() -> None:
    """A lawn across a hall: the field across it is 3× as long, so people walk around it
    when the detour is short and across it when going around is far."""
    lawn = (0.0, 0.0, 4.0, 4.0, 0.0, 0.0, 0.03)  # 8 m × 8 m, 3 cm high: walkable
    place = _place(30.0, 20.0, [Entrance((-15.0, 0.0), 0.0, 3.0)], [lawn], ("grass",))
    grid = build_grid(place, 0.25)
    r, c = grid.cell_of(np.array([[0.0, 0.0], [8.0, 0.0]]))
    assert grid.cost[r[0], c[0]] == GRASS_COST and grid.cost[r[1], c[1]] == 1.0
    assert grid.free[r[0], c[0]]
    field = flow_field(grid, np.array([[-3.0, 0.0]]), 0.1)
    d = field.distance_m[r[0], c[0]]  # 3 m, all of it on grass
    assert d == pytest.approx(3 * 3.0, rel=0.1)
    # from one side of the lawn to the other: 8 m straight across (24 m of cost) loses
    # against walking around its 8 m side (~4 + 8 + 4 m)
    across = flow_field(grid, np.array([[-4.4, 0.0]]), 0.1)
    r2, c2 = grid.cell_of(np.array([[4.4, 0.0]]))
    assert 14.0 < across.distance_m[r2[0], c2[0]] < 18.0


def test_route_choice_is_a_logit_on_the_detour_length() -> None:
    """A block off-centre in a hall: detours via decision points are taken with probability
    ``∝ exp(-extra / λ)`` (λ = 0.05 · trip + 0.5 m), at most 35 % together; some go round
    the far side of the block."""
    block = (0.0, 2.0, 2.0, 5.0, 0.0, 0.0, 1.2)  # 4 m × 10 m, from y = -3 to 7
    entrances = [
        Entrance((-10.0, 0.0), 0.0, 3.0, "main_door"),
        Entrance((10.0, 0.0), math.pi, 3.0, "main_door"),
    ]
    place = _place(20.0, 20.0, entrances, [block], ("wall",))
    grid = build_grid(place, 0.25)
    goals = Goals(grid, place, location_style(place, 0.0, np.random.default_rng(0)), 0.0)
    start = np.array([-8.0, 0.0])
    direct = goals.distance(np.array([1]), start[None])[0]
    to_via = np.array([goals.distance(np.array([v]), start[None])[0] for v in goals.via_ids])
    to_goal = goals.distance(np.full(len(goals.vias), 1), goals.vias)
    extra = to_via + to_goal - direct
    # the independent computation of the choice probabilities: via points less than 1 m out
    # of the way, or within 2 m of the start or the goal, are no detour
    detour = (extra > 1.0) & (to_via > 2.0) & (to_goal > 2.0)
    weight = np.where(detour, np.exp(-extra / (0.05 * direct + 0.5)), 0.0)
    weight *= min(1.0, 0.35 / weight.sum())
    rng = np.random.default_rng(0)
    n = 4000
    chosen = np.array([goals.choose_via(start, 1, rng) for _ in range(n)])
    freq = np.array([np.mean(chosen == v) for v in goals.via_ids])
    np.testing.assert_allclose(freq, weight, atol=0.02)
    assert np.mean(chosen < 0) == pytest.approx(1 - weight.sum(), abs=0.03)
    north = goals.vias[:, 1] > 7.0  # beyond the block's far end
    assert np.sum(freq[north]) > 0.005
    assert np.all(extra[north] > 3.0)


def test_wall_spots_are_beside_walls_and_clear_of_entrances() -> None:
    entrances = [Entrance((-10.0, 0.0), 0.0, 3.0), Entrance((10.0, 0.0), math.pi, 3.0)]
    place = _place(20.0, 12.0, entrances)
    grid = build_grid(place, 0.25)
    spots = wall_spots(grid, place.entrances)
    assert 4 <= len(spots) <= 8
    xy = np.array([s[0] for s in spots])
    assert np.all(grid.sample(grid.clearance_m, xy) <= 0.25)
    for e in entrances:
        assert np.all(np.hypot(*(xy - np.array(e.centre_xy)).T) >= 0.5 * e.width_m + 2.0)
    gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    assert np.min(gaps[np.triu_indices(len(xy), 1)]) >= 4.0
    # they face into the room
    for p, facing in spots:
        ahead = p + 0.5 * np.array([math.cos(facing), math.sin(facing)])
        assert grid.sample(grid.clearance_m, ahead[None])[0] > 0.25


def test_fields_of_spots_are_computed_when_needed_and_evicted_when_idle() -> None:
    seats = tuple(Attractor("seat", (x, 4.0), -math.pi / 2) for x in np.arange(-8.0, 9.0, 1.0))
    place = _place(20.0, 10.0, [Entrance((-10.0, 0.0), 0.0, 2.0)], attractors=seats)
    grid = build_grid(place, 0.25)
    style = location_style(place, 0.0, np.random.default_rng(0))
    goals = Goals(grid, place, style, keep_sign=1.0, cache_size=4)
    first_seat = goals.n_exits
    assert goals.slot_of[first_seat] < 0  # nothing computed up front
    in_use = np.array([first_seat])
    goals.ensure(in_use, in_use)
    for g in range(first_seat + 1, first_seat + 10):
        goals.ensure(np.array([g]), in_use)
    assert goals.slot_of[first_seat] >= 0  # in use: never evicted
    assert np.count_nonzero(goals.slot_of[goals.n_exits : goals.n_exits + 17] >= 0) <= 4
    # a cached field is that goal's field
    g = first_seat + 9
    ref = flow_field(grid, goals.spots[9].approach_xy, 0.25)
    np.testing.assert_allclose(goals.distance_m[goals.slot_of[g]], ref.distance_m, rtol=1e-6)
