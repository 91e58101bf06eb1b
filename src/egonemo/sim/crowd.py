"""Pedestrians: arrivals through entrances, routing on distance fields, social forces.

Walkers enter through the layout's entrances, each heading for an exit (chosen with the
location's own entrance popularity) and sometimes first for an attractor (a counter, a door, a
spot to stand) where they dwell a while. They follow the descent direction of their goal's
geodesic distance field (:mod:`egonemo.sim.navigation`) and interact through a vectorised
social-force model (Helbing & Molnár): a drive to their preferred velocity, anisotropic
exponential repulsion from each other and from the robot, a sideways push to the right when
someone comes towards them (the location's right-hand tendency), repulsion from walls through
the clearance field and a little noise. A hard constraint keeps every body centre on walkable
cells, so nobody walks through walls or obstacles. Standing groups and seated people stay put
for the whole sequence.

Why hand-written: existing social-force packages are unmaintained, slow or lack the hooks
used here (right-hand bias, dwelling, static people, a robot obstacle); see
``reference/simulation.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from egonemo.config import ConfigError
from egonemo.geometry import FloatArray
from egonemo.sim.layouts import Layout
from egonemo.sim.navigation import FlowField, WalkGrid, flow_field

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

WALK, DWELL, STAND, SIT = 0, 1, 2, 3
"""Modes: walking to a goal, waiting at an attractor, standing in a group, seated."""

VISIT_KINDS = ("counter", "stand", "door")
STRIDE_M = 1.4
"""Length of one gait cycle (two steps); the legs swing once per stride."""


@dataclass(frozen=True)
class CrowdConfig:
    """The pedestrians of a sequence."""

    density_range_per_m2: tuple[float, float] = (0.008, 0.08)
    """Walkers per m² of walkable floor, drawn log-uniformly per sequence (sparse to busy)."""
    min_walkers: int = 2
    """At least this many walkers are aimed for."""
    max_walkers: int = 60
    """At most this many walkers are aimed for."""
    speed_mean_mps: float = 1.3
    """Mean preferred walking speed."""
    speed_std_mps: float = 0.18
    """Spread of preferred speeds between people."""
    slow_fraction: float = 0.08
    """Share of slow walkers (elderly, strolling, on the phone)."""
    slow_speed_range_mps: tuple[float, float] = (0.5, 0.9)
    """Preferred speed of slow walkers."""
    height_mean_m: float = 1.72
    """Mean body height."""
    height_std_m: float = 0.08
    """Spread of body heights."""
    body_radius_m: float = 0.25
    """Radius of a body for social forces and walkability."""
    relaxation_s: float = 0.5
    """Time over which a walker regains its preferred velocity."""
    person_strength_mps2: float = 2.1
    """Strength of the repulsion between two people."""
    person_range_m: float = 0.3
    """Decay length of the repulsion between two people."""
    anisotropy: float = 0.4
    """Weight of people behind relative to people ahead (1: isotropic)."""
    wall_strength_mps2: float = 4.0
    """Strength of the repulsion from walls and obstacles."""
    wall_range_m: float = 0.15
    """Decay length of the wall repulsion."""
    noise_mps2: float = 0.15
    """Standard deviation of a random force (fluctuations of a walk)."""
    right_hand_range: tuple[float, float] = (0.0, 0.8)
    """Per-location strength of the sidestep to the right on meeting someone (× repulsion)."""
    visit_prob_range: tuple[float, float] = (0.05, 0.4)
    """Per-location probability that a walker first visits an attractor."""
    dwell_range_s: tuple[float, float] = (3.0, 25.0)
    """How long a visitor stays at an attractor."""
    seated_fraction_range: tuple[float, float] = (0.2, 0.7)
    """Per-sequence share of seats taken by seated people."""
    groups_per_100m2_range: tuple[float, float] = (0.0, 0.8)
    """Per-sequence number of standing groups per 100 m² of walkable floor."""
    group_size_range: tuple[int, int] = (2, 4)
    """Members of a standing group."""
    walking_group_prob: float = 0.2
    """Probability that an arrival comes with one or two companions who walk beside them."""
    group_cohesion_mps2: float = 1.5
    """Pull of a walking group's members towards its centre, per metre beyond 0.5 m."""
    robot_radius_m: float = 0.45
    """Pedestrians keep away from the robot as from a person of this radius."""
    grid_resolution_m: float = 0.2
    """Cell size of the walkable grid and the distance fields."""
    warmup_s: float = 8.0
    """Simulated time before the first frame, so the scene starts populated."""

    def __post_init__(self) -> None:
        lo, hi = self.density_range_per_m2
        if not 0.0 < lo <= hi:
            raise ConfigError("crowd.density_range_per_m2: expected 0 < low <= high")
        if not 0 <= self.min_walkers <= self.max_walkers:
            raise ConfigError("crowd.min_walkers/max_walkers: expected 0 <= min <= max")
        if self.speed_mean_mps <= 0 or self.speed_std_mps < 0:
            raise ConfigError("crowd.speed_mean_mps: expected a positive speed")
        if not 0.05 <= self.grid_resolution_m <= 1.0:
            raise ConfigError("crowd.grid_resolution_m: expected 0.05–1.0 m")


class LocationStyle(NamedTuple):
    """What stays the same between the sequences of one location."""

    entrance_weights: FloatArray
    """(E,) how popular each entrance is as a destination."""
    right_hand: float
    """Strength of the right-hand sidestep."""
    visit_prob: float
    """Probability that a walker visits an attractor first."""


def draw_style(layout: Layout, cfg: CrowdConfig, rng: np.random.Generator) -> LocationStyle:
    weights = rng.dirichlet(np.full(len(layout.entrances), 1.0)) + 0.05
    return LocationStyle(
        entrance_weights=weights / weights.sum(),
        right_hand=float(rng.uniform(*cfg.right_hand_range)),
        visit_prob=float(rng.uniform(*cfg.visit_prob_range)),
    )


class CrowdFrame(NamedTuple):
    """Everyone present at one instant."""

    track_id: IntArray
    """(N,) per-sequence ids, from 1."""
    xy: FloatArray
    """(N, 2) body centres, scene frame."""
    velocity: FloatArray
    """(N, 2) m/s."""
    facing_rad: FloatArray
    """(N,) body orientation."""
    height_m: FloatArray
    """(N,) standing height."""
    mode: IntArray
    """(N,) WALK, DWELL, STAND or SIT."""
    gait_phase_rad: FloatArray
    """(N,) stride phase."""


class Crowd:
    """The state of all pedestrians of one sequence; advance it with :meth:`step`."""

    def __init__(
        self,
        layout: Layout,
        grid: WalkGrid,
        cfg: CrowdConfig,
        style: LocationStyle,
        rng: np.random.Generator,
    ) -> None:
        self.layout, self.grid, self.cfg, self.style, self.rng = layout, grid, cfg, style, rng
        self.time_s = 0.0
        entrances = layout.entrances
        self.visit_spots = [a for a in layout.attractors if a.kind in VISIT_KINDS][:12]
        goal_r = 0.6
        self.fields: list[FlowField] = []
        for ent in entrances:
            # the goal is the strip of the opening, slightly inside the region
            u = np.array([-math.sin(ent.inward_rad), math.cos(ent.inward_rad)])
            offsets = np.linspace(-0.5, 0.5, max(2, int(ent.width_m / 0.3))) * ent.width_m
            pts = np.asarray(ent.centre_xy) + offsets[:, None] * u
            self.fields.append(flow_field(grid, pts, goal_r))
        for spot in self.visit_spots:
            self.fields.append(flow_field(grid, np.asarray(spot.xy), 0.3))
        self.n_entrances = len(entrances)
        self.directions = np.stack([f.direction for f in self.fields])  # (G, H, W, 2)
        self.distances = np.stack([f.distance_m for f in self.fields])  # (G, H, W)
        grad_y, grad_x = np.gradient(grid.clearance_m)
        wall_grad = np.stack([grad_x, grad_y], axis=-1)  # (H, W, 2)
        norm = np.linalg.norm(wall_grad, axis=-1, keepdims=True)
        self.wall_dir = np.where(norm > 1e-9, wall_grad / np.maximum(norm, 1e-9), 0.0)
        self.spot_taken = np.zeros(len(self.visit_spots), dtype=bool)

        free_area = float(grid.free.sum()) * grid.resolution_m**2
        lo, hi = np.log(cfg.density_range_per_m2)
        density = float(np.exp(rng.uniform(lo, hi)))
        self.target_walkers = int(
            np.clip(round(density * free_area), cfg.min_walkers, cfg.max_walkers)
        )
        capacity = 4 * cfg.max_walkers + 200
        self.active = np.zeros(capacity, dtype=bool)
        self.pos = np.zeros((capacity, 2))
        self.vel = np.zeros((capacity, 2))
        self.v0 = np.zeros(capacity)
        self.goal = np.zeros(capacity, dtype=np.int64)
        self.exit = np.zeros(capacity, dtype=np.int64)
        self.spot = np.full(capacity, -1, dtype=np.int64)
        self.mode = np.zeros(capacity, dtype=np.int64)
        self.track_id = np.zeros(capacity, dtype=np.int64)
        self.height = np.zeros(capacity)
        self.facing = np.zeros(capacity)
        self.phase = np.zeros(capacity)
        self.dwell_until = np.zeros(capacity)
        self.group = np.full(capacity, -1, dtype=np.int64)
        self.next_id = 1
        self._place_static(free_area)
        self._place_initial_walkers()

    # ------------------------------------------------------------------ population

    def _new_slot(self) -> int | None:
        free_slots = np.flatnonzero(~self.active)
        if free_slots.size == 0:
            return None
        i = int(free_slots[0])
        self.active[i] = True
        self.track_id[i] = self.next_id
        self.next_id += 1
        self.height[i] = self.rng.normal(self.cfg.height_mean_m, self.cfg.height_std_m)
        self.phase[i] = self.rng.uniform(0, 2 * math.pi)
        self.vel[i] = 0.0
        self.spot[i] = -1
        self.group[i] = -1
        return i

    def _release(self, i: int) -> None:
        if self.spot[i] >= 0:
            self.spot_taken[self.spot[i]] = False
        self.spot[i] = -1
        self.active[i] = False

    def _place_static(self, free_area: float) -> None:
        cfg, rng = self.cfg, self.rng
        seats = [a for a in self.layout.attractors if a.kind == "seat"]
        share = rng.uniform(*cfg.seated_fraction_range)
        for seat in seats:
            if rng.random() < share and (i := self._new_slot()) is not None:
                self.pos[i] = seat.xy
                self.facing[i] = seat.facing_rad
                self.mode[i] = SIT
        n_groups = rng.poisson(rng.uniform(*cfg.groups_per_100m2_range) * free_area / 100.0)
        gx, gy = self.grid.cell_centres()
        roomy = np.flatnonzero((self.grid.clearance_m > 0.9).reshape(-1))
        for _ in range(int(n_groups)):
            if roomy.size == 0:
                break
            k = int(roomy[rng.integers(roomy.size)])
            centre = np.array([gx.reshape(-1)[k], gy.reshape(-1)[k]])
            if self._occupied(centre, 1.6):
                continue
            size = int(rng.integers(cfg.group_size_range[0], cfg.group_size_range[1] + 1))
            radius = rng.uniform(0.4, 0.6) if size > 2 else rng.uniform(0.35, 0.45)
            start = rng.uniform(0, 2 * math.pi)
            for m in range(size):
                a = start + 2 * math.pi * m / size + rng.uniform(-0.2, 0.2)
                p = centre + radius * np.array([math.cos(a), math.sin(a)])
                if self.grid.is_free(p[None])[0] and (i := self._new_slot()) is not None:
                    self.pos[i] = p
                    self.facing[i] = (a + math.pi) % (2 * math.pi)
                    self.mode[i] = STAND

    def _occupied(self, p: FloatArray, dist: float) -> bool:
        if not self.active.any():
            return False
        d = np.linalg.norm(self.pos[self.active] - p, axis=1)
        return bool(np.any(d < dist))

    def _choose_exit(self, entered: int) -> int:
        w = self.style.entrance_weights.copy()
        if w.size > 1:
            w[entered] *= 0.05  # rarely straight back out
        return int(self.rng.choice(w.size, p=w / w.sum()))

    def _start_walker(self, i: int, entered: int) -> None:
        cfg, rng = self.cfg, self.rng
        if rng.random() < cfg.slow_fraction:
            self.v0[i] = rng.uniform(*cfg.slow_speed_range_mps)
        else:
            self.v0[i] = max(0.6, rng.normal(cfg.speed_mean_mps, cfg.speed_std_mps))
        self.mode[i] = WALK
        self.exit[i] = self._choose_exit(entered)
        self.goal[i] = self.exit[i]
        free_spots = np.flatnonzero(~self.spot_taken)
        if free_spots.size and rng.random() < self.style.visit_prob:
            s = int(free_spots[rng.integers(free_spots.size)])
            if np.isfinite(self.sample_distance(self.n_entrances + s, self.pos[i])):
                self.spot_taken[s] = True
                self.spot[i] = s
                self.goal[i] = self.n_entrances + s

    def add_walker(self, xy: FloatArray, exit_index: int, speed_mps: float) -> int:
        """Place a walker at ``xy`` heading for entrance ``exit_index``; returns its track id."""
        i = self._new_slot()
        if i is None:
            raise ConfigError("crowd: no room for another walker (raise crowd.max_walkers)")
        self.pos[i] = xy
        self.mode[i] = WALK
        self.v0[i] = speed_mps
        self.exit[i] = self.goal[i] = exit_index
        direction = self._desired(np.array([i]))[0]
        self.vel[i] = speed_mps * direction
        self.facing[i] = math.atan2(direction[1], direction[0]) % (2 * math.pi)
        return int(self.track_id[i])

    def sample_distance(self, goal: int, xy: FloatArray) -> float:
        r, c = self.grid.cell_of(np.asarray(xy, dtype=float).reshape(1, 2))
        return float(self.distances[goal, r[0], c[0]])

    def _place_initial_walkers(self) -> None:
        gx, gy = self.grid.cell_centres()
        cells = np.flatnonzero((self.grid.clearance_m > 0.2).reshape(-1))
        if cells.size == 0:
            raise ConfigError(f"layout {self.layout.family}: no walkable floor")
        for _ in range(int(0.8 * self.target_walkers)):
            k = int(cells[self.rng.integers(cells.size)])
            p = np.array([gx.reshape(-1)[k], gy.reshape(-1)[k]])
            if self._occupied(p, 0.8):
                continue
            i = self._new_slot()
            if i is None:
                break
            self.pos[i] = p
            self._start_walker(i, int(self.rng.integers(self.n_entrances)))
            if not np.isfinite(self.sample_distance(int(self.goal[i]), p)):
                self._release(i)  # a pocket of floor with no way out
                continue
            direction = self._desired(np.array([i]))[0]
            self.vel[i] = self.v0[i] * direction
            self.facing[i] = math.atan2(direction[1], direction[0]) % (2 * math.pi)

    def _spawn(self, dt_s: float) -> None:
        walking = np.count_nonzero(self.active & (self.mode <= DWELL))
        missing = self.target_walkers - walking
        if missing <= 0 or self.rng.random() >= min(1.0, dt_s * missing / 2.0):
            return
        e = int(self.rng.choice(self.n_entrances, p=self.style.entrance_weights))
        ent = self.layout.entrances[e]
        inward = np.array([math.cos(ent.inward_rad), math.sin(ent.inward_rad)])
        along = np.array([-inward[1], inward[0]])
        offset = self.rng.uniform(-0.5, 0.5) * max(ent.width_m - 0.6, 0.0)
        for depth in (0.4, 0.8, 1.2):
            p = np.asarray(ent.centre_xy) + offset * along + depth * inward
            if self.grid.is_free(p[None])[0]:
                break
        else:
            return
        if self._occupied(p, 0.8) or (i := self._new_slot()) is None:
            return
        self.pos[i] = p
        self._start_walker(i, e)
        self.vel[i] = self.v0[i] * inward
        self.facing[i] = ent.inward_rad % (2 * math.pi)
        if self.rng.random() < self.cfg.walking_group_prob:
            self._add_companions(i, p, along, inward)

    def _add_companions(
        self, leader: int, p: FloatArray, along: FloatArray, inward: FloatArray
    ) -> None:
        """One or two people beside (or behind) ``leader``, sharing its exit and pace."""
        count = int(self.rng.integers(1, 3))
        joined = False
        for k in range(count):
            side = 1.0 if k == 0 else -1.0
            for q in (p + side * 0.7 * along, p - 0.7 * inward + side * 0.3 * along):
                if self.grid.is_free(q[None])[0] and not self._occupied(q, 0.5):
                    break
            else:
                continue
            if (j := self._new_slot()) is None:
                return
            self.pos[j] = q
            self.mode[j] = WALK
            self.v0[j] = self.v0[leader]
            self.exit[j] = self.goal[j] = self.exit[leader]
            self.vel[j] = self.vel[leader]
            self.facing[j] = self.facing[leader]
            self.group[j] = self.track_id[leader]
            joined = True
        if joined:  # a group walks straight to its exit together
            self.group[leader] = self.track_id[leader]
            if self.spot[leader] >= 0:
                self.spot_taken[self.spot[leader]] = False
                self.spot[leader] = -1
            self.goal[leader] = self.exit[leader]

    # ------------------------------------------------------------------ dynamics

    def _desired(self, idx: IntArray) -> FloatArray:
        """(M, 2) unit directions of people ``idx`` towards their goals."""
        g = self.grid
        xy = self.pos[idx]
        fx = np.clip((xy[:, 0] - g.origin_xy[0]) / g.resolution_m, 0, g.shape[1] - 1.001)
        fy = np.clip((xy[:, 1] - g.origin_xy[1]) / g.resolution_m, 0, g.shape[0] - 1.001)
        c0, r0 = fx.astype(np.int64), fy.astype(np.int64)
        tx, ty = (fx - c0)[:, None], (fy - r0)[:, None]
        d = self.directions
        goal = self.goal[idx]
        vec = (1 - ty) * ((1 - tx) * d[goal, r0, c0] + tx * d[goal, r0, c0 + 1]) + ty * (
            (1 - tx) * d[goal, r0 + 1, c0] + tx * d[goal, r0 + 1, c0 + 1]
        )
        norm = np.linalg.norm(vec, axis=1, keepdims=True)
        return np.where(norm > 1e-6, vec / np.maximum(norm, 1e-6), 0.0)

    def step(self, dt_s: float, robot_xy: FloatArray, robot_vel: FloatArray) -> None:
        """Advance everyone by ``dt_s``; the robot at ``robot_xy`` is avoided like a person."""
        self._spawn(dt_s)
        idx = np.flatnonzero(self.active)
        movers = idx[self.mode[idx] == WALK]
        if movers.size:
            self._move(movers, idx, dt_s, robot_xy, robot_vel)
        self._arrivals()
        speed = np.linalg.norm(self.vel, axis=1)
        self.phase = (self.phase + 2 * math.pi * speed / STRIDE_M * dt_s) % (2 * math.pi)
        self.time_s += dt_s

    def _move(
        self,
        movers: IntArray,
        everyone: IntArray,
        dt_s: float,
        robot_xy: FloatArray,
        robot_vel: FloatArray,
    ) -> None:
        cfg = self.cfg
        p, v = self.pos[movers], self.vel[movers]
        e = self._desired(movers)
        force = (self.v0[movers, None] * e - v) / cfg.relaxation_s

        # other people and the robot as sources of repulsion
        src_p = np.vstack([self.pos[everyone], robot_xy[None]])
        src_v = np.vstack([self.vel[everyone], robot_vel[None]])
        src_r = np.append(np.full(everyone.size, cfg.body_radius_m), cfg.robot_radius_m)
        diff = p[:, None, :] - src_p[None, :, :]  # (M, S, 2) from source to me
        dist = np.linalg.norm(diff, axis=-1)
        is_self = movers[:, None] == np.append(everyone, -1)[None, :]
        near = (dist < 4.0) & ~is_self
        dist_safe = np.maximum(dist, 1e-3)
        n = diff / dist_safe[..., None]
        cos_phi = -np.einsum("msk,mk->ms", n, e)  # > 0: the source is ahead
        weight = cfg.anisotropy + (1 - cfg.anisotropy) * 0.5 * (1 + cos_phi)
        mag = cfg.person_strength_mps2 * np.exp(
            (cfg.body_radius_m + src_r - dist) / cfg.person_range_m
        )
        mag = np.where(near, mag, 0.0)
        force += np.einsum("ms,msk->mk", mag * weight, n)
        closing = np.einsum("msk,msk->ms", src_v[None] - v[:, None], n) > 0
        side = np.where(near & closing, mag * np.clip(cos_phi, 0.0, 1.0), 0.0).sum(axis=1)
        right = np.stack([e[:, 1], -e[:, 0]], axis=1)
        force += self.style.right_hand * side[:, None] * right

        # walking groups hold together: a pull towards the centre of the members walking
        grouped = self.group[movers] >= 0
        if grouped.any():
            walking = everyone[self.mode[everyone] == WALK]
            for g in np.unique(self.group[movers[grouped]]):
                members = walking[self.group[walking] == g]
                if members.size < 2:
                    continue
                centre = self.pos[members].mean(axis=0)
                mine = grouped & (self.group[movers] == g)
                offset = centre - p[mine]
                gap = np.linalg.norm(offset, axis=1, keepdims=True)
                pull = cfg.group_cohesion_mps2 * np.maximum(gap - 0.5, 0.0)
                force[mine] += pull * offset / np.maximum(gap, 1e-6)

        # walls through the clearance field
        clearance = self.grid.sample(self.grid.clearance_m, p)
        wall = self.grid.sample(self.wall_dir, p)
        force += cfg.wall_strength_mps2 * np.exp(-clearance / cfg.wall_range_m)[:, None] * wall
        force += self.rng.normal(0.0, cfg.noise_mps2, size=force.shape)

        v_new = v + dt_s * force
        speed = np.linalg.norm(v_new, axis=1, keepdims=True)
        limit = 1.3 * self.v0[movers, None]
        v_new = np.where(speed > limit, v_new * limit / np.maximum(speed, 1e-9), v_new)
        p_new = p + dt_s * v_new
        # hard constraint: never onto a cell that is not walkable; slide along the blocked axis
        ok = self.grid.is_free(p_new)
        if not ok.all():
            bad = ~ok
            only_x = np.column_stack([p_new[:, 0], p[:, 1]])
            only_y = np.column_stack([p[:, 0], p_new[:, 1]])
            use_x = bad & self.grid.is_free(only_x)
            use_y = bad & ~use_x & self.grid.is_free(only_y)
            stuck = bad & ~use_x & ~use_y
            p_new[use_x] = only_x[use_x]
            v_new[use_x, 1] = 0.0
            p_new[use_y] = only_y[use_y]
            v_new[use_y, 0] = 0.0
            p_new[stuck] = p[stuck]
            v_new[stuck] = 0.0
        self.pos[movers], self.vel[movers] = p_new, v_new
        speed = np.linalg.norm(v_new, axis=1)
        turning = speed > 0.3
        heading = np.arctan2(v_new[:, 1], v_new[:, 0])
        old = self.facing[movers]
        delta = np.angle(np.exp(1j * (heading - old)))
        self.facing[movers] = np.where(turning, (old + 0.3 * delta) % (2 * math.pi), old)

    def _arrivals(self) -> None:
        idx = np.flatnonzero(self.active & (self.mode <= DWELL))
        if idx.size == 0:
            return
        r, c = self.grid.cell_of(self.pos[idx])
        dist = self.distances[self.goal[idx], r, c]
        for i, d in zip(idx, dist, strict=True):
            if self.mode[i] == DWELL:
                if self.time_s >= self.dwell_until[i]:
                    self.spot_taken[self.spot[i]] = False
                    self.spot[i] = -1
                    self.mode[i] = WALK
                    self.goal[i] = self.exit[i]
                continue
            if self.goal[i] < self.n_entrances:
                if d < 0.5:
                    self._release(int(i))
            elif d < 0.35:
                spot = self.visit_spots[self.goal[i] - self.n_entrances]
                self.mode[i] = DWELL
                self.vel[i] = 0.0
                self.facing[i] = spot.facing_rad % (2 * math.pi)
                self.dwell_until[i] = self.time_s + self.rng.uniform(*self.cfg.dwell_range_s)

    def frame(self) -> CrowdFrame:
        """Everyone active now, ordered by track id."""
        idx = np.flatnonzero(self.active)
        idx = idx[np.argsort(self.track_id[idx], kind="stable")]
        return CrowdFrame(
            track_id=self.track_id[idx].copy(),
            xy=self.pos[idx].copy(),
            velocity=self.vel[idx].copy(),
            facing_rad=self.facing[idx].copy(),
            height_m=self.height[idx].copy(),
            mode=self.mode[idx].copy(),
            gait_phase_rad=self.phase[idx].copy(),
        )
