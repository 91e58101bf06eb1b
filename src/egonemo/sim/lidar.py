"""The two Velodyne VLP-16s of JRDB's robot, and pedestrians as the LiDAR sees them.

Each sensor is placed by JRDB's own calibration (:data:`egonemo.jrdb_format.JRDB_CALIBRATION`):
``scene_T_lidar = scene_T_base @ base_T_lidar``, the base origin ``base_height_m`` above the
floor. A sweep casts 16 beams (−15°…+15° in 2° steps) at every firing of one turn (1206 at
JRDB's 15 Hz, 0.2986° apart) in the sensor's own frame, exactly (:mod:`egonemo.sim.raycast`).
A beam returns from the first surface that returns it (glass passes 90% of beams on to what
lies behind), if its echo ``ρ cos θ / r²`` (reflectivity, incidence angle, range) is strong
enough and it survives a random dropout; then Gaussian range noise is added and the intensity
is ``255 ρ cos θ``. Points are returned in the sensor's own frame, as JRDB stores them;
:func:`count_returns` only counts the returns on each person, for label frames without a cloud.

A pedestrian is two legs (cylinders swinging along the heading with the gait phase), a torso
(a box turned with the body) and a head (a cylinder); a seated person has thighs (a box) and
shins instead of swinging legs. These parts occlude each other and the scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from egonemo.geometry import FloatArray, compose, yaw_from_pose
from egonemo.jrdb_format import JRDB_CALIBRATION, LIDARS
from egonemo.sim.raycast import HIT_FLOOR, NO_HIT, cast_rays, incidence_cosine

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


VLP16_FIRING_CYCLE_S = 55.296e-6
"""Time from one firing of the 16 lasers to the next (``VLP16_FIRING_TOFFSET`` of the ROS
velodyne driver and other VLP-16 packet decoders): 18,084 firings a second at any spin rate."""
JRDB_SPIN_RATE_HZ = 15.0
"""Turns per second of JRDB's two VLP-16s: their clouds come at ~15 Hz (14.7 Hz measured)."""
JRDB_AZIMUTH_STEP_DEG = 360.0 * JRDB_SPIN_RATE_HZ * VLP16_FIRING_CYCLE_S
"""0.2986°: the azimuth the head turns between two firings at 15 Hz (1206 firings a turn)."""


@dataclass(frozen=True)
class LidarConfig:
    """The VLP-16 sensor model."""

    elevations_deg: tuple[float, ...] = tuple(float(e) for e in range(-15, 16, 2))
    """Beam elevations of one sensor (VLP-16: 16 beams, −15° to +15° in 2° steps)."""
    azimuth_step_deg: float = JRDB_AZIMUTH_STEP_DEG
    """Horizontal angle between two firings: 360° × spin rate × 55.296 µs (VLP-16: 0.1° at
    5 Hz, 0.2° at 10 Hz, 0.4° at 20 Hz; JRDB's 15 Hz gives 0.2986°, 1206 firings a turn)."""
    max_range_m: float = 100.0
    """Nothing returns from farther (VLP-16 datasheet: up to 100 m)."""
    min_range_m: float = 0.4
    """Returns closer than this are dropped (the sensor's blind zone)."""
    detection_reflectivity: float = 0.1
    """Reflectivity of the reference target that :attr:`detection_range_m` is quoted for."""
    detection_range_m: float = 40.0
    """A diffuse target of :attr:`detection_reflectivity` seen face-on returns up to this
    range. The echo falls as reflectivity × cos(incidence) / range², so a return needs
    ``ρ cos θ / r² ≥ detection_reflectivity / detection_range_m²``: dark and grazing surfaces
    (far floor rings, walls seen end-on) vanish first."""
    range_noise_std_m: float = 0.015
    """Standard deviation of the Gaussian noise on every range (VLP-16 datasheet: ±3 cm
    typical accuracy, read as two standard deviations)."""
    dropout_prob: float = 0.01
    """Probability that a return is lost at random (on top of each surface's own return
    probability: glass passes most beams on to what lies behind it)."""
    intensity_noise_std: float = 4.0
    """Standard deviation of the noise on intensities (0–255 scale)."""
    use_numba: bool = True
    """Cast with the compiled kernel (numpy fallback otherwise; same ranges)."""

    def __post_init__(self) -> None:
        from egonemo.config import ConfigError

        if not self.elevations_deg or any(abs(e) >= 90 for e in self.elevations_deg):
            raise ConfigError("lidar.elevations_deg: expected angles strictly within ±90°")
        if not 0.0 < self.azimuth_step_deg <= 10.0:
            raise ConfigError("lidar.azimuth_step_deg: expected a value in (0, 10]")
        if not 0.0 <= self.dropout_prob < 1.0:
            raise ConfigError("lidar.dropout_prob: expected a probability in [0, 1)")
        if self.max_range_m <= self.min_range_m:
            raise ConfigError("lidar.max_range_m: must exceed lidar.min_range_m")
        if not 0.0 < self.detection_reflectivity <= 1.0:
            raise ConfigError("lidar.detection_reflectivity: expected a value in (0, 1]")
        if self.detection_range_m <= 0:
            raise ConfigError("lidar.detection_range_m: expected a positive range")

    @property
    def azimuths_rad(self) -> FloatArray:
        """(A,) azimuths of one turn in the sensor frame, from 0."""
        count = round(360.0 / self.azimuth_step_deg)
        return np.arange(count) * (2.0 * math.pi / count)

    @property
    def elevations_rad(self) -> FloatArray:
        out: FloatArray = np.radians(np.asarray(self.elevations_deg, dtype=float))
        return out

    @property
    def min_echo(self) -> float:
        """The weakest echo that still returns: ``ρ cos θ / r²`` of the reference target."""
        return self.detection_reflectivity / self.detection_range_m**2


class Primitives(NamedTuple):
    """2.5D primitives with an owner (person index, or −1 for the static scene)."""

    boxes: FloatArray
    """(B, 7) cx, cy, hx, hy, yaw, z_min, z_max in the scene frame (floor at z = 0)."""
    cylinders: FloatArray
    """(C, 5) cx, cy, r, z_min, z_max."""
    box_owner: IntArray
    """(B,) person index or −1."""
    cylinder_owner: IntArray
    """(C,) person index or −1."""
    box_reflectivity: FloatArray
    """(B,) surface reflectivity in [0, 1]."""
    cylinder_reflectivity: FloatArray
    """(C,) surface reflectivity in [0, 1]."""
    box_return_prob: FloatArray
    """(B,) probability that a beam hitting the box returns a point (glass: low)."""
    cylinder_return_prob: FloatArray
    """(C,) the same for cylinders."""

    @staticmethod
    def concat(a: Primitives, b: Primitives) -> Primitives:
        return Primitives(
            boxes=np.concatenate([a.boxes, b.boxes]),
            cylinders=np.concatenate([a.cylinders, b.cylinders]),
            box_owner=np.concatenate([a.box_owner, b.box_owner]),
            cylinder_owner=np.concatenate([a.cylinder_owner, b.cylinder_owner]),
            box_reflectivity=np.concatenate([a.box_reflectivity, b.box_reflectivity]),
            cylinder_reflectivity=np.concatenate(
                [a.cylinder_reflectivity, b.cylinder_reflectivity]
            ),
            box_return_prob=np.concatenate([a.box_return_prob, b.box_return_prob]),
            cylinder_return_prob=np.concatenate([a.cylinder_return_prob, b.cylinder_return_prob]),
        )

    @staticmethod
    def empty() -> Primitives:
        return Primitives(
            np.zeros((0, 7)),
            np.zeros((0, 5)),
            np.zeros(0, dtype=np.int64),
            np.zeros(0, dtype=np.int64),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0),
        )


class LidarScan(NamedTuple):
    """One sensor's returns."""

    points_lidar: npt.NDArray[np.float32]
    """(N, 4) x, y, z, intensity in the sensor's own frame."""
    owner: IntArray
    """(N,) person index each point fell on, or −1."""


PERSON_REFLECTIVITY = 0.25
FLOOR_REFLECTIVITY = 0.12
CEILING_REFLECTIVITY = 0.4


def body_primitives(
    xy: FloatArray,
    yaw_rad: FloatArray,
    speed_mps: FloatArray,
    gait_phase_rad: FloatArray,
    height_m: FloatArray,
    seated: npt.NDArray[np.bool_],
) -> Primitives:
    """Primitives of N people, owners 0..N−1 (indices into the inputs).

    Args:
        xy: (N, 2) body centres on the floor, scene frame.
        yaw_rad: (N,) facing directions.
        speed_mps: (N,) walking speeds (legs swing wider when faster).
        gait_phase_rad: (N,) phase of the stride.
        height_m: (N,) standing heights.
        seated: (N,) who sits (thighs forward, lower head).
    """
    n = xy.shape[0]
    fwd = np.stack([np.cos(yaw_rad), np.sin(yaw_rad)], axis=1)  # (N, 2)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], axis=1)
    owner = np.arange(n, dtype=np.int64)
    stride = 0.28 * np.minimum(speed_mps / 1.4, 1.0) * np.sin(gait_phase_rad)  # (N,)
    h = np.where(seated, 1.32 / 1.75 * height_m, height_m)
    hip = np.where(seated, 0.52, 0.48 * height_m)

    legs_xy = []
    for side in (1.0, -1.0):
        offset = np.where(seated, 0.42, side * stride)[:, None] * fwd + side * 0.1 * left
        legs_xy.append(xy + offset)
    leg_top = np.where(seated, 0.5, hip)
    legs = [np.column_stack([p, np.full(n, 0.075), np.zeros(n), leg_top]) for p in legs_xy]
    head = np.column_stack([xy, np.full(n, 0.095), h - 0.22, h])
    torso_top = h - 0.26
    torso = np.column_stack([xy, np.full(n, 0.11), np.full(n, 0.2), yaw_rad, hip, torso_top])
    thigh_xy = xy[seated] + 0.2 * fwd[seated]
    ns = thigh_xy.shape[0]
    thighs = np.column_stack(
        [
            thigh_xy,
            np.full(ns, 0.22),
            np.full(ns, 0.17),
            yaw_rad[seated],
            np.full(ns, 0.4),
            np.full(ns, 0.58),
        ]
    )
    boxes = np.concatenate([torso, thighs])
    cylinders = np.concatenate([*legs, head])
    return Primitives(
        boxes=boxes,
        cylinders=cylinders,
        box_owner=np.concatenate([owner, owner[seated]]),
        cylinder_owner=np.concatenate([owner, owner, owner]),
        box_reflectivity=np.full(boxes.shape[0], PERSON_REFLECTIVITY),
        cylinder_reflectivity=np.full(cylinders.shape[0], PERSON_REFLECTIVITY),
        box_return_prob=np.ones(boxes.shape[0]),
        cylinder_return_prob=np.ones(cylinders.shape[0]),
    )


def scene_T_lidars(scene_T_base: FloatArray) -> dict[str, FloatArray]:
    """Poses of both sensors in the scene frame, by JRDB's calibration."""
    return {name: compose(scene_T_base, JRDB_CALIBRATION[name].base_T_lidar()) for name in LIDARS}


class Sensor(NamedTuple):
    """One LiDAR of a rig (:mod:`egonemo.sim.sensors`)."""

    lidar: LidarConfig
    """Its beam pattern, firing rate and noise."""
    base_T_sensor: FloatArray
    """(4, 4) its pose in the base frame."""


def jrdb_sensors(cfg: LidarConfig) -> tuple[Sensor, ...]:
    """JRDB's rig: two sensors of ``cfg`` placed by JRDB's calibration, in ``LIDARS`` order."""
    return tuple(Sensor(cfg, JRDB_CALIBRATION[name].base_T_lidar()) for name in LIDARS)


class _Sweep(NamedTuple):
    """One sensor's cast: the first surface that returns along every ray."""

    range_m: FloatArray
    """(E, A) exact range, ``inf`` where nothing was hit."""
    hit: IntArray
    """(E, A) primitive index (boxes, then cylinders) or a ``HIT_*`` code."""
    azimuth_rad: FloatArray
    """(A,) azimuths in the scene frame."""


def _cast(
    cfg: LidarConfig,
    lidar_pose: FloatArray,
    prims: Primitives,
    ceiling_z: float,
    pass_draw: FloatArray,
    firings: IntArray | None = None,
) -> _Sweep:
    """Cast one sensor at all firings of a turn, or at the ``firings`` (A,) indices only.

    A beam passes a partly returning surface (glass) when its draw in ``pass_draw`` (E, A) is
    at least that surface's return probability, and then returns from the first fully
    returning surface behind it.
    """
    azimuths = cfg.azimuths_rad + float(yaw_from_pose(lidar_pose))
    if firings is not None:
        azimuths = azimuths[firings]
    origin = lidar_pose[:3, 3]
    elevations = cfg.elevations_rad

    def cast(boxes: FloatArray, cylinders: FloatArray) -> tuple[FloatArray, IntArray]:
        return cast_rays(
            origin,
            azimuths,
            elevations,
            boxes,
            cylinders,
            floor_z=0.0,
            ceiling_z=ceiling_z,
            max_range_m=cfg.max_range_m,
            use_numba=cfg.use_numba,
        )

    range_m, hit = cast(prims.boxes, prims.cylinders)
    return_prob = np.concatenate([prims.box_return_prob, prims.cylinder_return_prob])
    partial = return_prob < 1.0
    if partial.any():
        on = hit >= 0
        passes = np.zeros(hit.shape, dtype=bool)
        passes[on] = pass_draw[on] >= return_prob[hit[on]]
        if passes.any():
            n_box = prims.boxes.shape[0]
            solid_box, solid_cyl = ~partial[:n_box], ~partial[n_box:]
            behind_range, behind = cast(prims.boxes[solid_box], prims.cylinders[solid_cyl])
            index = np.concatenate([np.flatnonzero(solid_box), n_box + np.flatnonzero(solid_cyl)])
            behind = np.where(behind >= 0, index[np.maximum(behind, 0)], behind)
            range_m = np.where(passes, behind_range, range_m)
            hit = np.where(passes, behind, hit)
    return _Sweep(range_m, hit, azimuths)


def _echo(
    cfg: LidarConfig,
    sweep: _Sweep,
    origin: FloatArray,
    prims: Primitives,
    e_idx: IntArray,
    a_idx: IntArray,
) -> FloatArray:
    """(K,) reflectivity × cos(incidence) of the surfaces hit by rays (e_idx, a_idx)."""
    el = cfg.elevations_rad[e_idx]
    az = sweep.azimuth_rad[a_idx]
    direction = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    h = sweep.hit[e_idx, a_idx]
    cos_incidence = incidence_cosine(
        origin,
        direction,
        sweep.range_m[e_idx, a_idx],
        h,
        prims.boxes,
        prims.cylinders,
        use_numba=cfg.use_numba,
    )
    refl = np.concatenate([prims.box_reflectivity, prims.cylinder_reflectivity])
    surface = np.where(h == HIT_FLOOR, FLOOR_REFLECTIVITY, CEILING_REFLECTIVITY)
    if refl.size:
        surface = np.where(h >= 0, refl[np.maximum(h, 0)], surface)
    out: FloatArray = surface * cos_incidence
    return out


def _strong_enough(cfg: LidarConfig, echo: FloatArray, range_m: FloatArray) -> BoolArray:
    """Which returns are strong enough to be detected (see ``LidarConfig.detection_range_m``)."""
    out: BoolArray = echo >= cfg.min_echo * range_m**2
    return out


def scan(
    cfg: LidarConfig,
    scene_T_base: FloatArray,
    prims: Primitives,
    ceiling_z: float,
    rng: np.random.Generator,
) -> dict[str, LidarScan]:
    """Both of JRDB's sensors' scans of the scene (see :func:`scan_rig`), by file name."""
    scans = scan_rig(jrdb_sensors(cfg), scene_T_base, prims, ceiling_z, rng)
    return dict(zip(LIDARS, scans, strict=True))


def scan_rig(
    sensors: tuple[Sensor, ...],
    scene_T_base: FloatArray,
    prims: Primitives,
    ceiling_z: float,
    rng: np.random.Generator,
) -> list[LidarScan]:
    """Every sensor's scan of the scene from the base pose ``scene_T_base`` (z = base height).

    The floor is the plane z = 0 of the scene frame; ``ceiling_z`` is ``inf`` outdoors. A ray
    returns a point when its first surface returns it (glass passes most beams on), its echo
    ``ρ cos θ / r²`` is strong enough, it survives the random dropout and its noisy range
    lies in ``[min_range_m, max_range_m]``. Intensity is ``255 ρ cos θ`` plus noise.
    """
    owners = np.concatenate([prims.box_owner, prims.cylinder_owner])
    out: list[LidarScan] = []
    for cfg, base_T_sensor in sensors:
        pose = compose(scene_T_base, base_T_sensor)
        elevations = cfg.elevations_rad
        grid = (elevations.size, cfg.azimuths_rad.size)
        # Draw every random number for the full grid so the stream never depends on the scene.
        pass_draw = rng.random(grid)
        noise = rng.normal(0.0, cfg.range_noise_std_m, size=grid)
        dropped = rng.random(grid) < cfg.dropout_prob
        intensity_noise = rng.normal(0.0, cfg.intensity_noise_std, size=grid)
        sweep = _cast(cfg, pose, prims, ceiling_z, pass_draw)
        noisy = sweep.range_m + noise
        keep = (sweep.hit != NO_HIT) & ~dropped & (noisy >= cfg.min_range_m)
        keep &= noisy <= cfg.max_range_m
        # firing order: azimuth-major, beams within one firing
        a_idx, e_idx = np.nonzero(keep.T)
        echo = _echo(cfg, sweep, pose[:3, 3], prims, e_idx, a_idx)
        strong = _strong_enough(cfg, echo, sweep.range_m[e_idx, a_idx])
        a_idx, e_idx, echo = a_idx[strong], e_idx[strong], echo[strong]
        r = noisy[e_idx, a_idx]
        el, az = elevations[e_idx], cfg.azimuths_rad[a_idx]
        xyz = np.column_stack(
            [r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)]
        )
        # the VLP-16 reports 8-bit calibrated reflectivities: whole numbers 0–255
        intensity = np.rint(np.clip(255.0 * echo + intensity_noise[e_idx, a_idx], 0.0, 255.0))
        h = sweep.hit[e_idx, a_idx]
        point_owner = np.where(h >= 0, owners[np.maximum(h, 0)] if owners.size else -1, -1)
        out.append(
            LidarScan(
                points_lidar=np.column_stack([xyz, intensity]).astype(np.float32),
                owner=point_owner.astype(np.int64),
            )
        )
    return out


def count_returns(
    cfg: LidarConfig,
    scene_T_base: FloatArray,
    prims: Primitives,
    ceiling_z: float,
    n_owners: int,
    rng: np.random.Generator,
    sensors: tuple[Sensor, ...] | None = None,
) -> IntArray:
    """(n_owners,) returns of both sensors on each owner 0..n_owners−1, no points made.

    ``sensors``: the rig (default JRDB's, two sensors of ``cfg``).
    The rules of :func:`scan` (glass, echo strength, dropouts, blind zone), without the range
    noise, which moves a count only where a person stands at the blind zone's edge. Cheap
    enough to run at every label frame, where no cloud is written.
    """
    owners = np.concatenate([prims.box_owner, prims.cylinder_owner])
    counts = np.zeros(n_owners, dtype=np.int64)
    if not owners.size or n_owners == 0:
        return counts
    partial = bool(np.any(prims.box_return_prob < 1.0) or np.any(prims.cylinder_return_prob < 1.0))
    rig = jrdb_sensors(cfg) if sensors is None else sensors
    for cfg, base_T_sensor in rig:  # each sensor's own pattern from here on
        pose = compose(scene_T_base, base_T_sensor)
        # only the firings whose beams can reach a person: the rest cannot change a count
        firings = _firings_towards(cfg, pose, prims, owners >= 0)
        grid = (cfg.elevations_rad.size, firings.size)
        pass_draw = rng.random(grid) if partial else np.zeros(grid)
        sweep = _cast(cfg, pose, prims, ceiling_z, pass_draw, firings)
        on_person = sweep.hit >= 0
        on_person[on_person] = owners[sweep.hit[on_person]] >= 0
        on_person &= (sweep.range_m >= cfg.min_range_m) & (sweep.range_m <= cfg.max_range_m)
        e_idx, a_idx = np.nonzero(on_person)
        echo = _echo(cfg, sweep, pose[:3, 3], prims, e_idx, a_idx)
        kept = _strong_enough(cfg, echo, sweep.range_m[e_idx, a_idx])
        kept &= rng.random(kept.size) >= cfg.dropout_prob
        who = owners[sweep.hit[e_idx[kept], a_idx[kept]]]
        counts += np.bincount(who, minlength=n_owners)[:n_owners]
    return counts


def _firings_towards(
    cfg: LidarConfig, lidar_pose: FloatArray, prims: Primitives, selected: BoolArray
) -> IntArray:
    """Sorted indices of the firings of a turn whose azimuth meets the bounding circle of a
    ``selected`` (P,) primitive (boxes, then cylinders), seen from the sensor."""
    n_az = cfg.azimuths_rad.size
    step = 2.0 * math.pi / n_az
    centre = np.concatenate([prims.boxes[:, :2], prims.cylinders[:, :2]])[selected]
    radius = np.concatenate(
        [np.hypot(prims.boxes[:, 2], prims.boxes[:, 3]), prims.cylinders[:, 2]]
    )[selected]
    offset = centre - lidar_pose[:2, 3]
    dist = np.hypot(offset[:, 0], offset[:, 1])
    if np.any(dist <= radius):  # the sensor stands inside one: every firing may meet it
        return np.arange(n_az)
    bearing = np.arctan2(offset[:, 1], offset[:, 0]) - float(yaw_from_pose(lidar_pose))
    half = np.arcsin(radius / dist) + 1e-9
    first = np.floor((bearing - half) / step).astype(np.int64)
    last = np.ceil((bearing + half) / step).astype(np.int64)
    width = last - first + 1
    if np.any(width >= n_az):
        return np.arange(n_az)
    lo = first % n_az
    hi = lo + width  # one past the window's end, up to 2 n_az − 1
    wraps = hi > n_az
    mark = np.zeros(n_az + 1, dtype=np.int64)  # +1 where a window starts, −1 past its end
    np.add.at(mark, lo, 1)
    np.add.at(mark, np.minimum(hi, n_az), -1)
    np.add.at(mark, np.zeros(int(wraps.sum()), dtype=np.int64), 1)
    np.add.at(mark, hi[wraps] - n_az, -1)
    out: IntArray = np.flatnonzero(np.cumsum(mark[:n_az]) > 0)
    return out
