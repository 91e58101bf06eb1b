"""Layout families: variety, well-formed entrances, reachable goals, plausible heights."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point

from egonemo.config import ConfigError
from egonemo.sim.layouts import FAMILIES, make_layout
from egonemo.sim.navigation import build_grid, flow_field

SEEDS = [0, 1, 2]


@pytest.mark.parametrize("family", list(FAMILIES))
def test_each_family_varies_in_size_and_shape(family: str) -> None:
    layouts = [make_layout(family, np.random.default_rng(s)) for s in range(6)]
    areas = {round(lay.region.area, 3) for lay in layouts}
    n_prims = {len(lay.box_kinds) + len(lay.cylinder_kinds) for lay in layouts}
    assert len(areas) == 6
    assert len(n_prims) >= 2
    assert all(lay.family == family for lay in layouts)


@pytest.mark.parametrize("family", list(FAMILIES))
@pytest.mark.parametrize("seed", SEEDS)
def test_entrances_are_on_the_boundary_and_reachable(family: str, seed: int) -> None:
    layout = make_layout(family, np.random.default_rng(seed))
    assert len(layout.entrances) >= 2 or family == "cafe"
    boundary = layout.region.exterior
    for ent in layout.entrances:
        assert boundary.distance(Point(ent.centre_xy)) < 1e-6
        inside = (
            ent.centre_xy[0] + 0.5 * math.cos(ent.inward_rad),
            ent.centre_xy[1] + 0.5 * math.sin(ent.inward_rad),
        )
        assert layout.region.contains(Point(inside)), "inward heading must point inside"
    grid = build_grid(layout, body_radius_m=0.25, resolution_m=0.2)
    assert grid.free.sum() * 0.04 > 0.3 * layout.region.area  # most of the floor is walkable
    first = flow_field(grid, np.asarray(layout.entrances[0].centre_xy), 0.6)
    for ent in layout.entrances[1:]:
        r, c = grid.cell_of(np.asarray(ent.centre_xy)[None] + 0.0)
        near = first.distance_m[max(r[0] - 4, 0) : r[0] + 5, max(c[0] - 4, 0) : c[0] + 5]
        assert np.isfinite(near).any(), f"entrance at {ent.centre_xy} unreachable"


@pytest.mark.parametrize("family", list(FAMILIES))
def test_primitive_heights_match_their_kind(family: str) -> None:
    expected = {
        "wall": (1.0, 4.0),  # interior walls 2.5–4 m; fences of a gate from 1 m
        "table": (0.7, 1.1),
        "bench": (0.4, 0.9),
        "kerb": (0.1, 0.2),
        "railing": (0.8, 1.4),
        "chair": (0.4, 0.95),
    }
    for seed in range(4):
        layout = make_layout(family, np.random.default_rng(seed))
        tops: dict[str, list[float]] = {}
        for kind, top in zip(layout.box_kinds, layout.boxes[:, 6], strict=True):
            tops.setdefault(kind, []).append(top)
        for kind, top in zip(layout.cylinder_kinds, layout.cylinders[:, 4], strict=True):
            tops.setdefault(kind, []).append(top)
        for kind, (lo, hi) in expected.items():
            for top in tops.get(kind, []):
                assert lo <= top <= hi, f"{family} {kind} top at {top:.2f} m"
        if layout.indoor:
            walls = [
                t for k, t in zip(layout.box_kinds, layout.boxes[:, 6], strict=True) if k == "wall"
            ]
            assert walls and min(walls) >= 2.5
        assert np.all(layout.boxes[:, 6] > layout.boxes[:, 5])
        assert np.all(layout.cylinders[:, 4] > layout.cylinders[:, 3])


def test_cafe_has_tables_chairs_counter_and_seats() -> None:
    layout = make_layout("cafe", np.random.default_rng(3))
    kinds = set(layout.box_kinds) | set(layout.cylinder_kinds)
    assert {"table", "chair", "counter"} <= kinds
    assert sum(a.kind == "seat" for a in layout.attractors) >= 4
    assert any(a.kind == "counter" for a in layout.attractors)


def test_same_seed_same_layout() -> None:
    a = make_layout("lobby", np.random.default_rng(11))
    b = make_layout("lobby", np.random.default_rng(11))
    np.testing.assert_array_equal(a.boxes, b.boxes)
    np.testing.assert_array_equal(a.cylinders, b.cylinders)
    assert a.entrances == b.entrances


def test_unknown_family_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="atrium"):
        make_layout("atrium", np.random.default_rng(0))
