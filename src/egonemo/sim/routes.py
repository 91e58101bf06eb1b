"""Where people go: destinations weighted by what a scan shows, and routes among alternatives.

**Destinations.** Every entrance is also an exit. Its weight is
``ENTRANCE_KIND_WEIGHT[kind] × width_m`` (unknown kinds count as ``side_door``): the capacity
of an opening grows linearly with its width (Hoogendoorn & Daamen 2005, *Transportation
Science* 39; Seyfried et al. 2009, *Transportation Science* 43), and a main door carries far
more traffic than an office door. Each attractor has the weight of its kind
(:data:`ACTIVITIES`), on the same scale (the exits of a place weigh 1 together). Both are
multiplied by a small per-location log-normal noise, so two recordings of one place share one
set of weights. The kind factors and the activity table are design choices, not measurements.

**Waiting spots.** Besides the layout's attractors the crowd finds spots along walls, pillars
and furniture (:func:`wall_spots`): free cells right beside something, in a space at least
~2.6 m wide, away from entrances, spread out by farthest-point sampling. Deterministic in the
grid, so the same at every sequence of a place.

**Route choice.** :func:`decision_points` spreads points over the roomy floor; a walker may go
via one of them instead of straight to its goal (around an obstacle on the other side, along
another aisle). A via point with detour ``extra`` (metres beyond the shortest path) weighs
``exp(-extra / λ)`` against the direct route's 1, with ``λ`` growing with the trip's length (a
logit model of route choice, as in Hoogendoorn & Bovy 2004, *Transportation Research B* 38);
via points less than 1 m out of the way are the direct route, and detours together never
take more than 35 % of the walkers.

**Distance fields** of all goals (:class:`Goals`) are computed by
:func:`egonemo.sim.navigation.flow_field`: exits and decision points up front, spots when
first chosen (a café or an auditorium has hundreds of seats), kept in a bounded cache.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from egonemo.geometry import FloatArray
from egonemo.sim.layouts import Entrance, Layout
from egonemo.sim.navigation import WalkGrid, flow_field

IntArray = npt.NDArray[np.int64]

#: Relative traffic per metre of opening, by entrance kind.
ENTRANCE_KIND_WEIGHT: dict[str, float] = {
    "main_door": 6.0,
    "corridor_end": 2.0,
    "open_edge": 1.2,
    "gate": 1.2,
    "crossing": 1.2,
    "stairs": 1.5,
    "side_door": 0.5,
}


class Activity(NamedTuple):
    """What people do at one kind of attractor."""

    weight: float
    """Attractiveness of one spot, relative to all exits of the place together."""
    stay_s: tuple[float, float]
    """How long a visit lasts, drawn log-uniformly."""
    seated: bool
    """They sit there (mode SIT) rather than stand and wait (DWELL)."""


#: Kind of spots the crowd finds along walls and pillars itself (:func:`wall_spots`).
WALL_SPOT = "wall_spot"

#: Activities by attractor kind; unknown kinds are treated as ``wait``.
ACTIVITIES: dict[str, Activity] = {
    "seat": Activity(0.04, (40.0, 900.0), True),
    "counter": Activity(0.06, (10.0, 60.0), False),
    "stand": Activity(0.03, (10.0, 60.0), False),
    "door": Activity(0.03, (10.0, 60.0), False),
    "poster": Activity(0.03, (4.0, 20.0), False),
    "bus_stop": Activity(0.08, (30.0, 300.0), False),
    "wait": Activity(0.02, (15.0, 120.0), False),
    WALL_SPOT: Activity(0.008, (10.0, 90.0), False),
}


def activity(kind: str) -> Activity:
    """The activity at an attractor of ``kind`` (``wait`` for kinds not in the table)."""
    return ACTIVITIES.get(kind, ACTIVITIES["wait"])


def entrance_weight(entrance: Entrance) -> float:
    """Traffic weight of an entrance before per-location noise: kind factor × width."""
    factor = ENTRANCE_KIND_WEIGHT.get(entrance.kind, ENTRANCE_KIND_WEIGHT["side_door"])
    return factor * entrance.width_m


class LocationStyle(NamedTuple):
    """What stays the same between the sequences of one location."""

    entrance_weights: FloatArray
    """(E,) share of the traffic each entrance carries (sums to 1)."""
    attractor_weights: FloatArray
    """(A,) attractiveness of each of the layout's attractors, on the exits' scale."""
    keep_sign: float = 1.0
    """The place's traffic convention: +1 keep right, −1 keep left, 0 none."""
    compliance: float = 1.0
    """Share of the people walking alone who follow the convention (groups follow it more)."""
    shuttle_share: float = 0.0
    """Share of visits followed by a trip to another spot of the place (goal to goal)."""


def location_style(layout: Layout, noise_sigma: float, rng: np.random.Generator) -> LocationStyle:
    """Weights from the layout's visible structure, times a log-normal noise of ``noise_sigma``."""
    ent = np.array([entrance_weight(e) for e in layout.entrances], dtype=float)
    ent = ent * np.exp(rng.normal(0.0, noise_sigma, ent.size))
    att = np.array([activity(a.kind).weight for a in layout.attractors], dtype=float)
    att = att * np.exp(rng.normal(0.0, noise_sigma, att.size))
    return LocationStyle(ent / ent.sum(), att)


class Spot(NamedTuple):
    """A place people go to and stay a while."""

    kind: str
    """Attractor kind, or :data:`WALL_SPOT`."""
    xy: FloatArray
    """(2,) where they stand or sit."""
    facing_rad: float
    """Which way they face there."""
    approach_xy: FloatArray
    """(2,) the walkable point they walk to (a seat itself lies inside its furniture)."""
    weight: float
    """Attractiveness (see :class:`Activity`)."""


def _nearest_free(
    grid: WalkGrid, xy: FloatArray, prefer_xy: FloatArray, radius_m: float
) -> FloatArray:
    """The free cell centre within ``radius_m`` of ``xy`` closest to ``prefer_xy`` (else ``xy``)."""
    r, c = grid.cell_of(np.asarray(xy, dtype=float).reshape(1, 2))
    k = math.ceil(radius_m / grid.resolution_m)
    h, w = grid.shape
    rows = np.arange(max(0, r[0] - k), min(h, r[0] + k + 1))
    cols = np.arange(max(0, c[0] - k), min(w, c[0] + k + 1))
    gx, gy = np.meshgrid(
        grid.origin_xy[0] + grid.resolution_m * cols, grid.origin_xy[1] + grid.resolution_m * rows
    )
    near = grid.free[np.ix_(rows, cols)] & ((gx - xy[0]) ** 2 + (gy - xy[1]) ** 2 <= radius_m**2)
    if not near.any():
        return np.asarray(xy, dtype=float)
    d2 = np.where(near, (gx - prefer_xy[0]) ** 2 + (gy - prefer_xy[1]) ** 2, np.inf)
    best = int(np.argmin(d2))
    return np.array([gx.reshape(-1)[best], gy.reshape(-1)[best]])


def wall_spots(
    grid: WalkGrid,
    entrances: tuple[Entrance, ...],
    spacing_m: float = 4.0,
    max_spots: int = 8,
) -> list[tuple[FloatArray, float]]:
    """Spots beside walls, pillars and furniture where people wait: (xy, facing) pairs.

    Candidates are free cells next to a non-free one, where the floor is at least ~2.6 m wide
    (someone waiting there does not block the way) and at least 2 m beyond every entrance;
    farthest-point sampling keeps them ``spacing_m`` apart. Facing is away from the wall.
    """
    res = grid.resolution_m
    edge = grid.free & (grid.clearance_m <= res * 1.01)
    roomy = ndimage.maximum_filter(grid.clearance_m, size=round(3.0 / res) | 1) >= 1.0
    cand = edge & roomy
    gx, gy = grid.cell_centres()
    for e in entrances:
        cand &= np.hypot(gx - e.centre_xy[0], gy - e.centre_xy[1]) >= 0.5 * e.width_m + 2.0
    pts = np.column_stack([gx[cand], gy[cand]])
    if len(pts) == 0:
        return []
    grad_y, grad_x = np.gradient(ndimage.gaussian_filter(grid.clearance_m, 1.0))
    normal = np.column_stack([grad_x[cand], grad_y[cand]])
    chosen = _farthest_points(
        pts, spacing_m, max_spots, start=int(np.argmin(pts[:, 0] + pts[:, 1]))
    )
    return [(pts[k], math.atan2(normal[k, 1], normal[k, 0])) for k in chosen]


def _farthest_points(pts: FloatArray, spacing_m: float, max_points: int, start: int) -> list[int]:
    """Indices of up to ``max_points`` of ``pts`` (N, 2), each ≥ ``spacing_m`` from the others."""
    chosen = [start]
    d = np.hypot(*(pts - pts[start]).T)
    while len(chosen) < max_points:
        k = int(np.argmax(d))
        if d[k] < spacing_m:
            break
        chosen.append(k)
        d = np.minimum(d, np.hypot(*(pts - pts[k]).T))
    return chosen


def decision_points(
    grid: WalkGrid, spacing_m: float = 5.0, max_points: int = 16, min_clearance_m: float = 0.8
) -> FloatArray:
    """(K, 2) via points spread over the roomy floor (farthest-point sampling, deterministic)."""
    gx, gy = grid.cell_centres()
    roomy = grid.clearance_m >= min_clearance_m
    pts = np.column_stack([gx[roomy], gy[roomy]])
    if len(pts) == 0:
        return np.zeros((0, 2))
    start = int(np.argmax(grid.clearance_m[roomy]))
    return pts[_farthest_points(pts, spacing_m, max_points, start)]


def opening_offsets(width_m: float, keep_sign: float, outward: bool) -> tuple[float, float]:
    """Range of offsets along an entrance (left of its inward heading) used going in or out.

    With a traffic convention, people use the keep-side half of an opening at least 2 m wide:
    leaving, their right is the entrance's left (offsets > 0 for ``keep_sign`` +1); entering,
    the other half. Narrower openings are used whole (single file, taking turns).
    """
    half = max(0.5 * width_m - 0.3, 0.0)
    if keep_sign == 0.0 or width_m < 2.0:
        return (-half, half)
    side = keep_sign if outward else -keep_sign
    lo, hi = 0.05 * width_m, max(half, 0.05 * width_m)
    return (lo, hi) if side > 0 else (-hi, -lo)


def _along(entrance: Entrance) -> FloatArray:
    """Unit vector along the opening, to the left of the inward heading."""
    return np.array([-math.sin(entrance.inward_rad), math.cos(entrance.inward_rad)])


class Goals:
    """Every destination of a place with its distance field: exits, spots, decision points.

    Goal ids: ``[0, E)`` the exits (one per entrance), ``[E, E + S)`` the spots,
    ``[E + S, E + S + V)`` the decision points. Fields of spots are computed when first needed
    and cached in at most ``cache_size`` slots (least recently used go first).
    """

    def __init__(
        self,
        grid: WalkGrid,
        layout: Layout,
        style: LocationStyle,
        keep_sign: float,
        cache_size: int = 32,
    ) -> None:
        self.grid = grid
        self.n_exits = len(layout.entrances)
        sources: list[tuple[FloatArray, float]] = []
        for ent in layout.entrances:
            lo, hi = opening_offsets(ent.width_m, keep_sign, outward=True)
            offsets = np.linspace(lo, hi, max(2, int((hi - lo) / 0.3) + 1))
            sources.append((np.asarray(ent.centre_xy) + offsets[:, None] * _along(ent), 0.6))
        self.spots: list[Spot] = []
        for att, w in zip(layout.attractors, style.attractor_weights, strict=True):
            xy = np.asarray(att.xy, dtype=float)
            ahead = xy + 0.6 * np.array([math.cos(att.facing_rad), math.sin(att.facing_rad)])
            seated = activity(att.kind).seated
            approach = _nearest_free(grid, xy, ahead if seated else xy, 1.2)
            self.spots.append(Spot(att.kind, xy, att.facing_rad, approach, float(w)))
        for xy, facing in wall_spots(grid, layout.entrances):
            self.spots.append(Spot(WALL_SPOT, xy, facing, xy, ACTIVITIES[WALL_SPOT].weight))
        self.vias = decision_points(grid)
        for spot in self.spots:
            sources.append((spot.approach_xy, 0.25))
        for via in self.vias:
            sources.append((via, 0.4))
        self._sources = sources
        self.n_spots = len(self.spots)
        self.n_goals = len(sources)
        lazy = np.zeros(self.n_goals, dtype=bool)
        lazy[self.n_exits : self.n_exits + self.n_spots] = True
        r, c = grid.cell_of(np.array([s.approach_xy for s in self.spots]).reshape(-1, 2))
        self.component: IntArray = ndimage.label(grid.free)[0]
        """(H, W) connected pieces of floor, numbered from 1 (0: not free)."""
        self.spot_component = self.component[r, c]
        """(S,) connected piece of floor each spot's approach lies on (0: none)."""
        self.spot_weight = np.array([s.weight for s in self.spots])
        n_pinned = int((~lazy).sum())
        capacity = n_pinned + min(int(lazy.sum()), cache_size)
        h, w = grid.shape
        self.distance_m = np.full((capacity, h, w), np.inf, dtype=np.float32)
        self.direction = np.zeros((capacity, h, w, 2), dtype=np.float32)
        self.slot_of = np.full(self.n_goals, -1, dtype=np.int64)
        self._slot_goal = np.full(capacity, -1, dtype=np.int64)
        self._last_use = np.zeros(capacity, dtype=np.int64)
        self._pinned = n_pinned
        self._clock = 0
        for g in np.flatnonzero(~lazy):
            self._load(int(g), self._free_slot(np.zeros(0, dtype=np.int64)))
        self.via_ids = np.arange(self.n_exits + self.n_spots, self.n_goals)

    def spot_of(self, goal: int) -> Spot:
        return self.spots[goal - self.n_exits]

    def is_spot(self, goals: IntArray) -> npt.NDArray[np.bool_]:
        out: npt.NDArray[np.bool_] = (goals >= self.n_exits) & (goals < self.n_exits + self.n_spots)
        return out

    def _free_slot(self, in_use: IntArray) -> int:
        empty = np.flatnonzero(self._slot_goal < 0)
        if empty.size:
            return int(empty[0])
        busy = np.isin(self._slot_goal, in_use)
        busy[: self._pinned] = True
        if busy.all():  # every cached field is in use: grow the cache
            self.distance_m = np.concatenate(
                [self.distance_m, np.full_like(self.distance_m[:1], np.inf)]
            )
            self.direction = np.concatenate([self.direction, np.zeros_like(self.direction[:1])])
            self._slot_goal = np.append(self._slot_goal, -1)
            self._last_use = np.append(self._last_use, 0)
            return len(self._slot_goal) - 1
        k = int(np.argmin(np.where(busy, np.iinfo(np.int64).max, self._last_use)))
        self.slot_of[self._slot_goal[k]] = -1
        return k

    def _load(self, goal: int, slot: int) -> None:
        pts, radius = self._sources[goal]
        field = flow_field(self.grid, pts, radius)
        self.distance_m[slot] = field.distance_m
        self.direction[slot] = field.direction
        self.slot_of[goal] = slot
        self._slot_goal[slot] = goal

    def ensure(self, goals: IntArray, in_use: IntArray) -> None:
        """Compute the fields of ``goals`` not cached, never evicting one of ``in_use``."""
        self._clock += 1
        for g in np.unique(goals[self.slot_of[goals] < 0]):
            self._load(int(g), self._free_slot(np.union1d(in_use, goals)))
        self._last_use[self.slot_of[goals]] = self._clock

    def direction_near(self, goals: IntArray, xy: FloatArray) -> FloatArray:
        """(M, 2) the direction of the cell nearest each point (cheaper than bilinear)."""
        r, c = self.grid.cell_of(xy)
        return np.asarray(self.direction[self.slot_of[goals], r, c], dtype=float)

    def distance(self, goals: IntArray, xy: FloatArray) -> FloatArray:
        """(M,) distance from points (M, 2) to their goals (M,); fields must be cached."""
        r, c = self.grid.cell_of(xy)
        return np.asarray(self.distance_m[self.slot_of[goals], r, c], dtype=float)

    def direction_at(self, goals: IntArray, xy: FloatArray) -> FloatArray:
        """(M, 2) unit directions towards the goals (bilinear between cells, zero if none)."""
        g = self.grid
        fx = np.minimum(
            np.maximum((xy[:, 0] - g.origin_xy[0]) / g.resolution_m, 0), g.shape[1] - 1.001
        )
        fy = np.minimum(
            np.maximum((xy[:, 1] - g.origin_xy[1]) / g.resolution_m, 0), g.shape[0] - 1.001
        )
        c0, r0 = fx.astype(np.int64), fy.astype(np.int64)
        tx, ty = (fx - c0)[:, None], (fy - r0)[:, None]
        d = self.direction
        s = self.slot_of[goals]
        vec = (1 - ty) * ((1 - tx) * d[s, r0, c0] + tx * d[s, r0, c0 + 1]) + ty * (
            (1 - tx) * d[s, r0 + 1, c0] + tx * d[s, r0 + 1, c0 + 1]
        )
        norm = np.linalg.norm(vec, axis=1, keepdims=True)
        return np.asarray(np.where(norm > 1e-6, vec / np.maximum(norm, 1e-6), 0.0))

    def choose_via(
        self,
        xy: FloatArray,
        goal: int,
        rng: np.random.Generator,
        min_scale_m: float = 0.5,
        max_detour: float = 0.35,
    ) -> int:
        """A decision point to pass on the way from ``xy`` to ``goal`` (its id), or -1 for none.

        Logit on the detour: weight ``exp(-extra / λ)`` with ``λ = 0.05 D + min_scale_m`` for a
        trip of length ``D``, against 1 for the direct route; a via point less than 1 m out of
        the way, or within 2 m of the start or the goal, is no detour; detours together take
        at most ``max_detour``.
        """
        if self.via_ids.size == 0:
            return -1
        ids = self.via_ids
        here = np.broadcast_to(xy, (ids.size, 2))
        direct = self.distance(np.array([goal]), xy[None])[0]
        to_via = self.distance(ids, here)
        via_to_goal = self.distance(np.full(ids.size, goal), self.vias)
        extra = to_via + via_to_goal - direct
        ok = np.isfinite(extra) & (extra > 1.0) & (to_via > 2.0) & (via_to_goal > 2.0)
        if not np.isfinite(direct) or not ok.any():
            return -1
        w = np.where(ok, np.exp(-np.where(ok, extra, 0.0) / (0.05 * direct + min_scale_m)), 0.0)
        total = w.sum()
        if total > max_detour:
            w *= max_detour / total
        k = int(rng.choice(ids.size + 1, p=np.append(w, max(0.0, 1.0 - w.sum()))))
        return int(ids[k]) if k < ids.size else -1

    def entry_point(self, entrance: Entrance, keep_sign: float, u: float) -> FloatArray:
        """(2,) where someone enters at fraction ``u`` ∈ [0, 1] across their half of the opening."""
        lo, hi = opening_offsets(entrance.width_m, keep_sign, outward=False)
        return np.asarray(np.asarray(entrance.centre_xy) + (lo + u * (hi - lo)) * _along(entrance))
