"""How a walker moves: the velocity it wants (lanes, wandering, speed) and the forces on it.

**Preferred direction.** Down the distance field of the current goal
(:class:`egonemo.sim.routes.Goals`), then:

- *Lanes.* With a traffic convention (``keep_side`` right or left) a walker probes the
  walkable grid sideways (the edge of the paved floor counts where paths run between lawns)
  and, where the floor is narrower than ``lane_open_width_m``, steers towards a line a
  quarter of the local width from the edge on its keep side. Two-way flows in corridors and
  along paths so split into two lanes, which way each runs fixed by the convention; in wide
  open space nothing pulls sideways (the weight fades out between ``lane_full_width_m`` and
  ``lane_open_width_m``). Lanes in counter-flow, and a side preference that differs between
  countries, are well documented (Helbing et al. 2001, *Environment and Planning B* 28;
  Kretz et al. 2006, *J. Stat. Mech.* P10001; Moussaïd et al. 2009, *Proc. R. Soc. B* 276).
- *Sidestep.* Someone coming towards a walker within ``sidestep_range_m`` and nearly in line
  makes it step to its keep side, more as they close in (the side preference in avoidance
  that Moussaïd et al. 2009 measured, amplified by both doing it).
- *Wandering.* A slowly varying heading offset (an Ornstein-Uhlenbeck process, std
  ``wander_std_rad``, time constant ``wander_time_s``), damped near walls and in lanes.
  Chosen by eye.

**Preferred speed.** A person's free speed ``v0`` times

- a turn factor, ``1 - turn_slowdown (1 - cos Δ) / 2`` for the change Δ of the path's
  direction 1.5 m ahead (people slow down in bends; Dias et al. 2014, *Transportation
  Research Record* 2421; Hannun et al. 2022, *PLoS ONE* 17(3));
- an obstacle factor, down to ``1 - obstacle_slowdown`` when brushing past walls;
- Weidmann's (1993) fundamental diagram, ``1 - exp(-γ (1/ρ - 1/ρ_max))`` with γ = 1.913 m⁻²
  and ρ_max = 5.4 m⁻², of the local density ρ (a Gaussian kernel over the neighbours);
- group factors set by the crowd (slower groups, catching up with one's group).

**Forces** (Helbing & Molnár 1995, *Phys. Rev. E* 51; the anisotropy as in Johansson,
Helbing & Shukla 2007, *Advances in Complex Systems* 10): relaxation to the preferred
velocity, exponential repulsion from people and the robot (weaker from behind), repulsion
from walls through the clearance field, a little noise. Neighbours come from a k-d tree
(``scipy.spatial.cKDTree``), so the cost grows with the number of close pairs, not with all
pairs. A hard constraint keeps every body centre on walkable cells, sliding along walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from egonemo.config import ConfigError
from egonemo.geometry import FloatArray
from egonemo.sim.navigation import WalkGrid

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Sign of the keep-side normal (to the right of the heading) for each traffic convention.
KEEP_SIGN: dict[str, float] = {"right": 1.0, "left": -1.0, "none": 0.0}


@dataclass(frozen=True)
class SpeedConfig:
    """How fast people walk (see the module docstring for the sources)."""

    outdoor_mps: float = 1.34
    """Mean free walking speed outdoors (Weidmann 1993: 1.34 ± 0.26 m/s)."""
    indoor_mps: float = 1.25
    """Mean free walking speed indoors: shorter trips, browsing, no hurry."""
    std_mps: float = 0.22
    """Spread of free speeds between people."""
    range_mps: tuple[float, float] = (0.55, 2.0)
    """Free speeds are clipped to this range."""
    slow_fraction: float = 0.05
    """Share of slow walkers (elderly, with a child, on the phone) …"""
    slow_range_mps: tuple[float, float] = (0.5, 0.85)
    """… and their free speed."""
    group_slowdown: float = 0.05
    """Relative speed lost per extra group member (Moussaïd et al. 2010: 3–6.5 %)."""
    turn_slowdown: float = 0.25
    """Share of the speed lost in a U-turn (half of it in a right-angle turn)."""
    obstacle_slowdown: float = 0.1
    """Share of the speed lost when brushing past an obstacle."""
    jam_gamma_per_m2: float = 1.913
    """γ of Weidmann's fundamental diagram."""
    jam_density_per_m2: float = 5.4
    """ρ_max of Weidmann's fundamental diagram (speed zero)."""
    density_kernel_m: float = 1.0
    """Standard deviation of the Gaussian kernel that measures the local density."""

    def __post_init__(self) -> None:
        if self.indoor_mps <= 0 or self.outdoor_mps <= 0:
            raise ConfigError("crowd.speed: expected positive mean speeds")
        if not 0.0 < self.range_mps[0] <= self.range_mps[1]:
            raise ConfigError("crowd.speed.range_mps: expected 0 < low <= high")


@dataclass(frozen=True)
class ForceConfig:
    """Steering and the social forces between people, walls and the robot."""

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
    noise_mps2: float = 0.1
    """Standard deviation of a random force (fluctuations of a walk)."""
    neighbour_range_m: float = 4.0
    """People farther apart than this do not interact."""
    sidestep_mps2: float = 1.2
    """Sideways acceleration to the keep side when someone comes straight towards you."""
    sidestep_range_m: float = 4.0
    """Distance at which the sidestep begins."""
    lane_gain: float = 0.6
    """Largest sideways component (× the heading) that steers a walker into its lane."""
    lane_full_width_m: float = 6.0
    """Floor narrower than this (across the heading): full lane keeping …"""
    lane_open_width_m: float = 10.0
    """… wider than this: open space, no lane keeping."""
    open_keep_bias: float = 0.3
    """Sideways component (× the heading) towards the keep side in open space, where no lane
    holds a walker: paths bow to the keep side (0.3 ≈ 17°, about 1.5 m off the straight line
    over 20 m), so the two directions of a path across a hall or a square pass each other on
    their keep sides instead of overlapping."""
    lane_smoothing_s: float = 0.7
    """Time constant over which the sideways probes are smoothed."""
    wander_std_rad: float = 0.12
    """Standard deviation of the slowly varying heading offset."""
    wander_time_s: float = 4.0
    """Time constant of the heading offset."""
    robot_radius_m: float = 0.45
    """Pedestrians keep away from the robot as from a person of this radius."""

    def __post_init__(self) -> None:
        if self.relaxation_s <= 0:
            raise ConfigError("crowd.forces.relaxation_s: expected a positive time")
        if not 0.0 < self.lane_full_width_m < self.lane_open_width_m:
            raise ConfigError("crowd.forces.lane_*_width_m: expected 0 < full < open")


def weidmann_speed_ratio(
    density_per_m2: FloatArray, gamma_per_m2: float = 1.913, jam_density_per_m2: float = 5.4
) -> FloatArray:
    """(…) speed over free speed at ``density_per_m2``: ``1 - exp(-γ (1/ρ - 1/ρ_max))``, ≥ 0."""
    rho = np.clip(np.asarray(density_per_m2, dtype=float), 1e-3, jam_density_per_m2)
    return np.asarray(1.0 - np.exp(-gamma_per_m2 * (1.0 / rho - 1.0 / jam_density_per_m2)))


def keep_normal(heading: FloatArray, keep_sign: float | FloatArray) -> FloatArray:
    """(M, 2) unit normals to headings (M, 2) towards the keep side (zero without one).

    ``keep_sign`` is one sign for all or one per walker (M,): +1 right, −1 left, 0 none.
    """
    sign = np.asarray(keep_sign, dtype=float)[..., None]
    return np.asarray(sign * np.column_stack([heading[:, 1], -heading[:, 0]]))


def rotate(vec: FloatArray, angle_rad: FloatArray) -> FloatArray:
    """(M, 2) vectors rotated counter-clockwise by ``angle_rad`` (M,)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.column_stack([c * vec[:, 0] - s * vec[:, 1], s * vec[:, 0] + c * vec[:, 1]])


def unit(vec: FloatArray) -> FloatArray:
    norm = np.linalg.norm(vec, axis=1, keepdims=True)
    return np.asarray(np.where(norm > 1e-9, vec / np.maximum(norm, 1e-9), 0.0))


class Lanes(NamedTuple):
    """What the sideways probes found for each walker."""

    steer: FloatArray
    """(M,) signed sideways component along the keep-side normal (> 0: towards the keep side)."""
    weight: FloatArray
    """(M,) 1 in a corridor, 0 in open space."""
    probes_m: FloatArray
    """(M, 2) smoothed free run to the keep side and to the other side."""


def lane_steer(
    grid: WalkGrid,
    xy: FloatArray,
    heading: FloatArray,
    keep_sign: float | FloatArray,
    shift_m: FloatArray,
    probes_m: FloatArray,
    blend: float,
    cfg: ForceConfig,
    inflation_m: float,
    paved: BoolArray | None = None,
) -> Lanes:
    """Steering of walkers at ``xy`` (M, 2) going ``heading`` (M, 2) into their lane.

    ``keep_sign`` is one sign for all or one per walker (M,); walkers without a keep side
    (sign 0) get no steer, no lane weight and no probes. The target is a quarter of the local
    width (wall to wall, ``inflation_m`` added back on each side of the free floor) from the
    keep-side wall, plus ``shift_m`` (M,) (a group member's place abreast). ``probes_m``
    (M, 2) are the previous smoothed probes (NaN for new walkers), blended with the new ones
    by ``blend`` ∈ (0, 1]. Where ``paved`` (H, W) is given, the edge of the paved floor (a
    path between lawns) is an edge too, for walkers on it.
    """
    m = len(xy)
    signs = np.broadcast_to(np.asarray(keep_sign, dtype=float), (m,))
    keepers = signs != 0.0
    if not keepers.all():
        out = Lanes(np.zeros(m), np.zeros(m), np.full((m, 2), np.nan))
        if keepers.any():
            k = keepers
            part = lane_steer(
                grid,
                xy[k],
                heading[k],
                signs[k],
                shift_m[k],
                probes_m[k],
                blend,
                cfg,
                inflation_m,
                paved,
            )
            out.steer[k], out.weight[k], out.probes_m[k] = part
        return out
    normal = keep_normal(heading, signs)
    reach = 0.5 * cfg.lane_open_width_m + 1.0
    on_path = grid.is_free(xy, paved) if paved is not None else np.zeros(m, dtype=bool)
    fresh = np.zeros((m, 2))
    for walkable, who in ((paved, on_path), (None, ~on_path)):
        if who.any():
            both = np.concatenate([normal[who], -normal[who]])
            run = grid.free_run_m(np.concatenate([xy[who], xy[who]]), both, reach, walkable, 0.3)
            fresh[who] = run.reshape(2, -1).T
    probes = np.where(np.isnan(probes_m), fresh, probes_m + blend * (fresh - probes_m))
    width = probes.sum(axis=1) + 2 * inflation_m
    full, open_ = cfg.lane_full_width_m, cfg.lane_open_width_m
    weight = np.clip((open_ - width) / (open_ - full), 0.0, 1.0)
    free_width = np.maximum(width - 2 * inflation_m, 0.0)
    target = np.clip(np.maximum(0.25 * width - inflation_m, 0.0) + shift_m, 0.0, free_width)
    error = probes[:, 0] - target
    steer = cfg.lane_gain * np.clip(error / 0.5, -1.0, 1.0) * weight
    return Lanes(steer, weight, probes)


def preferred_speed(
    v0_mps: FloatArray,
    turn_cos: FloatArray,
    clearance_m: FloatArray,
    density_per_m2: FloatArray,
    cfg: SpeedConfig,
) -> FloatArray:
    """(M,) the speed each walker wants now (see the module docstring)."""
    turn = 1.0 - cfg.turn_slowdown * 0.5 * (1.0 - np.clip(turn_cos, -1.0, 1.0))
    near = 1.0 - cfg.obstacle_slowdown * np.clip(1.0 - clearance_m / 0.3, 0.0, 1.0)
    jam = weidmann_speed_ratio(density_per_m2, cfg.jam_gamma_per_m2, cfg.jam_density_per_m2)
    return np.asarray(v0_mps * turn * near * jam)


class Pairs(NamedTuple):
    """Directed pairs (mover ← source) closer than the neighbour range."""

    mover: IntArray
    """(P,) index into the movers."""
    source: IntArray
    """(P,) index into the sources."""
    offset: FloatArray
    """(P, 2) mover minus source position."""
    dist_m: FloatArray
    """(P,) their distance (at least 1 mm)."""


def neighbour_pairs(
    mover_xy: FloatArray, source_xy: FloatArray, mover_source: IntArray, range_m: float
) -> Pairs:
    """All (mover, source) pairs within ``range_m``; ``mover_source`` (M,) is each mover's own
    index among the sources (−1 if none), so nobody is their own neighbour."""
    if len(mover_xy) == 0 or len(source_xy) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Pairs(empty, empty, np.zeros((0, 2)), np.zeros(0))
    found = cKDTree(mover_xy).sparse_distance_matrix(
        cKDTree(source_xy), range_m, output_type="ndarray"
    )
    i = found["i"].astype(np.int64)
    j = found["j"].astype(np.int64)
    keep = j != mover_source[i]
    i, j = i[keep], j[keep]
    offset = mover_xy[i] - source_xy[j]
    return Pairs(i, j, offset, np.maximum(np.hypot(offset[:, 0], offset[:, 1]), 1e-3))


def local_density(n_movers: int, pairs: Pairs, kernel_m: float) -> FloatArray:
    """(M,) people per m² around each mover (itself included), Gaussian kernel ``kernel_m``."""
    w = np.exp(-0.5 * (pairs.dist_m / kernel_m) ** 2)
    near = np.bincount(pairs.mover, w, minlength=n_movers)
    return np.asarray((1.0 + near) / (2 * math.pi * kernel_m**2))


def social_acceleration(
    heading: FloatArray,
    velocity: FloatArray,
    pairs: Pairs,
    source_velocity: FloatArray,
    source_radius_m: FloatArray,
    radius_m: float,
    same_group: BoolArray,
    keep_sign: float | FloatArray,
    cfg: ForceConfig,
) -> FloatArray:
    """(M, 2) repulsion from neighbours and the sidestep to the keep side, for M movers.

    ``heading`` (M, 2) is where each mover wants to go, ``velocity`` (M, 2) its velocity,
    ``source_velocity`` (S, 2) and ``source_radius_m`` (S,) describe the sources, and
    ``same_group`` (P,) marks pairs of one walking group (they repel only on contact and never
    sidestep for each other). ``keep_sign`` is one sign for all movers or one each (M,); a
    mover without a keep side (0) does not sidestep.
    """
    m = len(heading)
    signs = np.broadcast_to(np.asarray(keep_sign, dtype=float), (m,))
    a, b = pairs.mover, pairs.source
    n = pairs.offset / pairs.dist_m[:, None]  # (P, 2) from source to mover
    e = heading[a]
    cos_phi = -(n[:, 0] * e[:, 0] + n[:, 1] * e[:, 1])  # > 0: the source is ahead
    weight = cfg.anisotropy + (1.0 - cfg.anisotropy) * 0.5 * (1.0 + cos_phi)
    mag = cfg.person_strength_mps2 * np.exp(
        (radius_m + source_radius_m[b] - pairs.dist_m) / cfg.person_range_m
    )
    mag = np.where(same_group, np.where(pairs.dist_m < 2 * radius_m, mag, 0.0), mag * weight)
    ax: FloatArray = np.bincount(a, mag * n[:, 0], minlength=m).astype(float)
    ay: FloatArray = np.bincount(a, mag * n[:, 1], minlength=m).astype(float)
    if signs.any():
        # someone ahead, coming towards me, nearly in my line: step to the keep side
        ahead = -(pairs.offset[:, 0] * e[:, 0] + pairs.offset[:, 1] * e[:, 1])
        keep = keep_normal(e, signs[a])
        lateral = -(pairs.offset[:, 0] * keep[:, 0] + pairs.offset[:, 1] * keep[:, 1])
        sv = source_velocity[b]
        oncoming = (sv[:, 0] * e[:, 0] + sv[:, 1] * e[:, 1]) < -0.3
        in_line = np.clip(1.0 - np.abs(lateral) / 0.9, 0.0, 1.0) * (lateral < 0.3)
        closeness = np.clip(1.0 - pairs.dist_m / cfg.sidestep_range_m, 0.0, 1.0)
        side = np.where(
            (ahead > 0) & oncoming & ~same_group, cfg.sidestep_mps2 * in_line * closeness, 0.0
        )
        total = np.bincount(a, side, minlength=m)
        mine = keep_normal(heading, signs)
        ax += total * mine[:, 0]
        ay += total * mine[:, 1]
    return np.column_stack([ax, ay])


def wall_acceleration(
    grid: WalkGrid, wall_dir: FloatArray, xy: FloatArray, clearance_m: FloatArray, cfg: ForceConfig
) -> FloatArray:
    """(M, 2) push away from walls and obstacles at ``xy`` (M, 2), whose clearance is
    ``clearance_m`` (M,); ``wall_dir`` (H, W, 2) points away from the nearest wall."""
    r, c = grid.cell_of(xy)
    away = wall_dir[r, c]
    clearance = clearance_m
    return np.asarray(
        cfg.wall_strength_mps2 * np.exp(-clearance / cfg.wall_range_m)[:, None] * away
    )


def integrate(
    grid: WalkGrid,
    xy: FloatArray,
    velocity: FloatArray,
    accel: FloatArray,
    dt_s: float,
    max_speed_mps: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """New positions and velocities (M, 2) after ``dt_s``, never onto a cell that is not free.

    A step into a wall keeps its component along the free axis (sliding) or stops.
    """
    v_new = velocity + dt_s * accel
    speed = np.linalg.norm(v_new, axis=1)
    scale = np.where(speed > max_speed_mps, max_speed_mps / np.maximum(speed, 1e-9), 1.0)
    v_new = v_new * scale[:, None]
    p_new = xy + dt_s * v_new
    ok = grid.is_free(p_new)
    if not ok.all():
        bad = ~ok
        only_x = np.column_stack([p_new[:, 0], xy[:, 1]])
        only_y = np.column_stack([xy[:, 0], p_new[:, 1]])
        use_x = bad & grid.is_free(only_x)
        use_y = bad & ~use_x & grid.is_free(only_y)
        stuck = bad & ~use_x & ~use_y
        p_new[use_x] = only_x[use_x]
        v_new[use_x, 1] = 0.0
        p_new[use_y] = only_y[use_y]
        v_new[use_y, 0] = 0.0
        p_new[stuck] = xy[stuck]
        v_new[stuck] = 0.0
    return p_new, v_new
