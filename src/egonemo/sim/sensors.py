"""Sensor rigs other than JRDB's: one VLP-16, a 32- or 64-beam LiDAR, mounted higher or tilted.

Real robots carry other LiDARs than JRDB's two VLP-16s. A *rig* is a list of :class:`Sensor`
(a beam pattern and a pose in the base frame); :class:`SensorConfig` draws one per sequence
(which rig, mounting height, tilt, spin rate, dropout), so that a world can train a model that
does not depend on one sensor, and a test world can be recorded under one fixed set-up.

Every rig is written in JRDB's layout so that the readers need nothing new: the points of all
its sensors are taken to the base frame, and re-expressed in the calibrated frames of JRDB's
two files (``upper_velodyne``, ``lower_velodyne``), alternating point by point between them
(a JRDB reader refuses an empty cloud). Merging the two files, as the readers do, gives the
rig's cloud in the base frame again (to float32 rounding). The default, JRDB's own rig
unperturbed, writes each sensor's points in its own file, unchanged.

Beam patterns are the datasheets': VLP-16 (16 beams, −15°…+15°), HDL-32E (32 beams,
−30.67°…+10.67°, 1.33° apart), Ouster OS1-64 (64 beams over 33.2°, 1024 firings a turn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from egonemo.config import ConfigError
from egonemo.geometry import FloatArray, compose, pose_from_xy_yaw
from egonemo.jrdb_format import JRDB_CALIBRATION, LIDARS
from egonemo.sim.lidar import VLP16_FIRING_CYCLE_S, LidarConfig, LidarScan, Sensor, jrdb_sensors


class Rig(NamedTuple):
    """The sensors of one sequence, and a one-line description for the ground truth."""

    sensors: tuple[Sensor, ...]
    description: str
    jrdb: bool
    """True for JRDB's own rig, unperturbed: each sensor writes its own file, as JRDB does."""
    written_T_base: FloatArray
    """(4, 4) the frame the cloud is written in, from the base frame: the rig's tilt, which
    the points are not corrected for (identity without tilt)."""


def _vlp16_step(spin_hz: float) -> float:
    return 360.0 * spin_hz * VLP16_FIRING_CYCLE_S


def _upper_z() -> float:
    return float(JRDB_CALIBRATION["upper_velodyne"].base_T_lidar()[2, 3])


def _rig_pattern(name: str, base: LidarConfig) -> tuple[Sensor, ...]:
    """The nominal sensors of a named rig."""
    if name == "jrdb":
        return jrdb_sensors(base)
    upper = np.eye(4)
    upper[2, 3] = _upper_z()
    if name == "vlp16":
        return (Sensor(replace(base, azimuth_step_deg=_vlp16_step(10.0)), upper),)
    if name == "hdl32":
        elevations = tuple(float(e) for e in np.linspace(-30.67, 10.67, 32))
        # HDL-32E at 10 Hz: 0.16° between firings (2,250 a turn)
        return (Sensor(replace(base, elevations_deg=elevations, azimuth_step_deg=0.16), upper),)
    if name == "os1-64":
        elevations = tuple(float(e) for e in np.linspace(-16.6, 16.6, 64))
        # Ouster OS1-64 in its 1024 × 10 Hz mode; range noise ±3 cm (1σ ≈ 1.5 cm) as the VLP-16's
        pattern = replace(base, elevations_deg=elevations, azimuth_step_deg=360.0 / 1024)
        return (Sensor(pattern, upper),)
    raise ConfigError(f"sensors.rigs: '{name}' is unknown; known: {', '.join(RIGS)}")


RIGS = ("jrdb", "vlp16", "hdl32", "os1-64")
"""Named rigs: JRDB's two VLP-16s; one VLP-16 (10 Hz) at JRDB's upper position; one HDL-32E;
one Ouster OS1-64, both at the upper position."""


def _check_range(name: str, pair: tuple[float, float], lo: float, hi: float) -> None:
    if len(pair) != 2 or not lo <= pair[0] <= pair[1] <= hi:
        raise ConfigError(f"sensors.{name}: expected [low, high] with {lo} <= low <= high <= {hi}")


@dataclass(frozen=True)
class SensorConfig:
    """Which LiDAR rig records each sequence, drawn anew per sequence.

    The defaults record every sequence with JRDB's rig, unperturbed (byte for byte what the
    simulator wrote before rigs existed).
    """

    rigs: tuple[str, ...] = ("jrdb",)
    """Named rigs (:data:`RIGS`), one drawn uniformly per sequence (name one twice to draw it
    more often)."""
    height_offset_range_m: tuple[float, float] = (0.0, 0.0)
    """Added to the height of every sensor of the rig (mounted higher or lower); the base frame,
    and so the floor's height in it, stays where it is."""
    tilt_std_deg: float = 0.0
    """Standard deviation of the rig's pitch and of its roll (each drawn), which the points are
    not corrected for: an uncalibrated tilted mount, the cloud written rotated about the base
    origin so that the floor slopes. The beams are cast level (the raycaster casts rings of
    constant elevation), so the rings do not tilt with it."""
    azimuth_step_scale_range: tuple[float, float] = (1.0, 1.0)
    """The rig's azimuth step is multiplied by a factor drawn from this range (spin rate)."""
    dropout_range: tuple[float, float] | None = None
    """Probability that a return is lost, drawn per sequence; ``None``: ``lidar.dropout_prob``."""

    def __post_init__(self) -> None:
        if not self.rigs:
            raise ConfigError("sensors.rigs: expected at least one rig")
        for name in self.rigs:
            if name not in RIGS:
                raise ConfigError(f"sensors.rigs: '{name}' is unknown; known: {', '.join(RIGS)}")
        _check_range("height_offset_range_m", self.height_offset_range_m, -1.0, 2.0)
        if not 0.0 <= self.tilt_std_deg <= 10.0:
            raise ConfigError("sensors.tilt_std_deg: expected a value in [0, 10]")
        _check_range("azimuth_step_scale_range", self.azimuth_step_scale_range, 0.25, 4.0)
        if self.dropout_range is not None:
            _check_range("dropout_range", self.dropout_range, 0.0, 0.9)

    @property
    def perturbs(self) -> bool:
        """Whether anything but JRDB's unperturbed rig can be drawn."""
        return (
            self.rigs != ("jrdb",) * len(self.rigs)
            or self.height_offset_range_m != (0.0, 0.0)
            or self.tilt_std_deg > 0.0
            or self.azimuth_step_scale_range != (1.0, 1.0)
            or self.dropout_range is not None
        )


def draw_rig(cfg: SensorConfig, base: LidarConfig, rng: np.random.Generator) -> Rig:
    """The rig of one sequence (JRDB's own, drawing nothing, unless ``cfg`` perturbs)."""
    if not cfg.perturbs:
        return Rig(jrdb_sensors(base), "jrdb", jrdb=True, written_T_base=np.eye(4))
    name = cfg.rigs[int(rng.integers(len(cfg.rigs)))]
    height = float(rng.uniform(*cfg.height_offset_range_m))
    pitch, roll = (float(a) for a in np.radians(rng.normal(0.0, cfg.tilt_std_deg, size=2)))
    scale = float(rng.uniform(*cfg.azimuth_step_scale_range))
    dropout = float(rng.uniform(*cfg.dropout_range)) if cfg.dropout_range else base.dropout_prob
    tilt = _tilt(pitch, roll)
    lift = pose_from_xy_yaw(0.0, 0.0, 0.0, height)
    sensors = []
    for lidar, pose in _rig_pattern(name, base):
        step = min(lidar.azimuth_step_deg * scale, 10.0)
        lidar = replace(lidar, azimuth_step_deg=step, dropout_prob=dropout)
        sensors.append(Sensor(lidar, compose(lift, pose)))
    description = (
        f"{name} height{height:+.2f}m pitch{math.degrees(pitch):+.1f}deg "
        f"roll{math.degrees(roll):+.1f}deg azimuth_step×{scale:.2f} dropout{dropout:.3f}"
    )
    return Rig(tuple(sensors), description, jrdb=False, written_T_base=tilt)


def _tilt(pitch_rad: float, roll_rad: float) -> FloatArray:
    """(4, 4) rotation by ``roll`` about x, then ``pitch`` about y."""
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    out = np.eye(4)
    out[:3, :3] = ry @ rx
    return out


def jrdb_files(rig: Rig, scans: list[LidarScan]) -> dict[str, np.ndarray]:
    """A rig's scans as JRDB's two files: ``(N, 4)`` points each, in that file's frame.

    The points of all sensors are taken to the base frame (then by the rig's uncorrected tilt),
    alternate between the files (JRDB's readers refuse an empty cloud) and are expressed in
    each file's calibrated frame, so that the readers' merge gives them back.
    """
    parts = []
    for one, (_, base_T_sensor) in zip(scans, rig.sensors, strict=True):
        pose = compose(rig.written_T_base, base_T_sensor)
        xyz = one.points_lidar[:, :3].astype(float) @ pose[:3, :3].T + pose[:3, 3]
        parts.append(np.column_stack([xyz, one.points_lidar[:, 3]]))
    points_base = np.concatenate(parts)
    out = {}
    for k, lidar in enumerate(LIDARS):
        part = points_base[k :: len(LIDARS)]
        lidar_T_base = np.linalg.inv(JRDB_CALIBRATION[lidar].base_T_lidar())
        xyz = part[:, :3].astype(float) @ lidar_T_base[:3, :3].T + lidar_T_base[:3, 3]
        out[lidar] = np.column_stack([xyz, part[:, 3]]).astype(np.float32)
    return out
