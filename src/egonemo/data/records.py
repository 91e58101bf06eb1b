"""Scan records: one LiDAR scan paired with the motion of its whole sequence (paper §3.2.1).

For every ``scan_every``-th frame (by dataset frame index, so JRDB's 15 Hz frames and the
synthetic world's every-20th clouds give the same records), a record holds the merged points
cropped to the 20 m × 20 m square around the sensor in that scan's base frame, every motion
sample of the sequence that falls in that square (moved into the same frame), the frequency
target, the visibility mask and the height-filtered occupancy image on the BEV grid of
:mod:`egonemo.data.grid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from egonemo.config import ConfigError
from egonemo.data.frequency import crop_to_bev, footprint_histogram, normalise_frequency
from egonemo.data.grid import BEV_CELLS, in_crop
from egonemo.data.ground import estimate_ground_z, occupancy_image
from egonemo.data.sequence import Sequence
from egonemo.data.visibility import visibility_mask
from egonemo.errors import DataError
from egonemo.geometry import invert, pose_from_xy_yaw, transform_points, wrap_angle, yaw_from_pose


@dataclass(frozen=True)
class RecordConfig:
    """How scan records are cut from a sequence."""

    scan_every: int = 20
    """A record for every frame whose dataset index is a multiple of this (paper: 20)."""
    visibility_azimuth_bins: int = 720
    """Azimuth bins of the visibility mask (720 = 0.5°)."""
    occupancy_min_height_m: float = 0.2
    """Returns lower than this above the estimated floor are ground (left out of occupancy)."""
    occupancy_max_height_m: float = 2.0
    """Returns higher than this above the floor are ceiling (left out of occupancy)."""
    ground_search_m: float = 0.3
    """The floor is searched within this distance of the median box bottom."""
    frequency_std_over_occupied: bool = True
    """Normalise the frequency histogram by the std of its non-empty cells (else of all)."""

    def __post_init__(self) -> None:
        for name in ("scan_every", "visibility_azimuth_bins"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"RecordConfig.{name} is {value!r}; expected an integer >= 1")
        heights = (self.occupancy_min_height_m, self.occupancy_max_height_m)
        if not (all(math.isfinite(h) for h in heights) and 0 <= heights[0] < heights[1]):
            raise ConfigError(
                f"RecordConfig.occupancy_min_height_m, occupancy_max_height_m are {heights}; "
                "need finite 0 <= occupancy_min_height_m < occupancy_max_height_m"
            )
        if not (math.isfinite(self.ground_search_m) and self.ground_search_m > 0):
            raise ConfigError(
                f"RecordConfig.ground_search_m is {self.ground_search_m!r}; expected a finite "
                "number > 0"
            )


@dataclass(frozen=True, eq=False)
class ScanRecord:
    """One training pair. Positions and headings are in the scan's base frame; maps are
    ``(100, 100)`` indexed ``[iy, ix]`` (see :mod:`egonemo.data.grid`)."""

    sequence: str
    frame_id: int
    t_s: float
    world_T_base: np.ndarray
    """(4, 4) pose of the scan."""
    points: np.ndarray
    """(N, 4) float32 x, y, z, intensity inside the crop."""
    sample_xy: np.ndarray
    """(M, 2) float32 motion-sample positions inside the crop."""
    sample_speed_mps: np.ndarray
    """(M,) float32."""
    sample_heading_rad: np.ndarray
    """(M,) float32 in [0, 2π), in the base frame."""
    sample_t_s: np.ndarray
    """(M,) float64 when each sample was observed (anywhere in the sequence)."""
    sample_track_id: np.ndarray
    """(M,) int64."""
    frequency: np.ndarray
    """(100, 100) float32 in [0, 1]."""
    visibility: np.ndarray
    """(100, 100) bool: seen by the LiDAR in this scan."""
    occupancy: np.ndarray
    """(100, 100) bool: a return between the floor and ceiling cuts."""
    ground_z_m: float
    """The sequence's floor height in the base frame."""


@dataclass
class SequenceRecords:
    """Records of one sequence and what happened on the way."""

    records: list[ScanRecord]
    num_samples: int
    """Motion samples of the whole sequence (world frame)."""
    num_dropped_points: int
    num_single_frame_tracks: int
    warnings: list[str] = field(default_factory=list)


def build_scan_records(seq: Sequence, cfg: RecordConfig) -> SequenceRecords:
    """Cut the scan records of a sequence; unreadable scans are skipped with a warning.

    Raises :class:`DataError` naming the sequence when none of its scans is readable, or when
    its boxes would need an absurd frequency raster.
    """
    boxes = seq.boxes()
    samples = seq.motion_samples()
    warnings = list(seq.warnings)  # after reading the labels, which may add some
    if len(boxes.t_s) == 0:
        warnings.append(
            f"{seq.name}: no pedestrian boxes; records carry no motion samples and a zero "
            "frequency map"
        )
    scans: list[tuple[int, np.ndarray]] = []
    dropped = 0
    wanted = np.flatnonzero(seq.frame_ids % cfg.scan_every == 0).tolist()
    unreadable: list[str] = []
    for i in wanted:
        try:
            scan = seq.read_scan(i)
        except DataError as err:
            warnings.append(f"{err}; skipped")
            unreadable.append(str(err))
            continue
        if scan.num_dropped:
            warnings.append(
                f"frame {int(seq.frame_ids[i])}: dropped {scan.num_dropped} non-finite points"
            )
        dropped += scan.num_dropped
        scans.append((i, scan.points))
    if wanted and not scans:
        raise DataError(
            f"{seq.name}: none of its {len(wanted)} scans at multiples of frame "
            f"{cfg.scan_every} is readable (first: {unreadable[0]})"
        )
    if not scans:
        warnings.append(f"{seq.name}: no readable scan at a multiple of {cfg.scan_every}")
        return SequenceRecords([], len(samples), dropped, seq.num_single_frame_tracks, warnings)

    try:
        ground = estimate_ground_z([p for _, p in scans], boxes.bottom_z_base, cfg.ground_search_m)
    except ValueError as err:
        ground = float(np.percentile(np.concatenate([p[:, 2] for _, p in scans]), 1))
        warnings.append(f"{seq.name}: {err}; using the 1st percentile of heights, {ground:.2f} m")
    try:
        hist = footprint_histogram(boxes)
    except DataError as err:
        raise DataError(f"{seq.name}: {err}") from err
    scores = hist._replace(values=normalise_frequency(hist.values, cfg.frequency_std_over_occupied))
    sample_xy_world = np.column_stack([samples["x"], samples["y"]])
    records = []
    for j, points in scans:
        pose = seq.world_T_base[j]
        # Motion is planar: move samples with the pose's x, y and yaw only.
        yaw = float(yaw_from_pose(pose))
        planar = pose_from_xy_yaw(pose[0, 3], pose[1, 3], yaw)
        xy = transform_points(invert(planar), sample_xy_world) if len(samples) else np.zeros((0, 2))
        inside = in_crop(xy)
        s = samples[inside]
        records.append(
            ScanRecord(
                sequence=seq.name,
                frame_id=int(seq.frame_ids[j]),
                t_s=float(seq.timestamps_s[j]),
                world_T_base=pose,
                points=points[in_crop(points)],
                sample_xy=xy[inside].astype(np.float32),
                sample_speed_mps=s["speed_mps"].astype(np.float32),
                sample_heading_rad=wrap_angle(s["heading_rad"] - yaw).astype(np.float32),
                sample_t_s=s["t_s"].astype(np.float64),
                sample_track_id=s["track_id"].astype(np.int64),
                frequency=crop_to_bev(scores, planar),
                visibility=visibility_mask(points, cfg.visibility_azimuth_bins),
                occupancy=occupancy_image(
                    points, ground, cfg.occupancy_min_height_m, cfg.occupancy_max_height_m
                ),
                ground_z_m=ground,
            )
        )
    assert all(r.frequency.shape == (BEV_CELLS, BEV_CELLS) for r in records)
    if seq.num_single_frame_tracks:
        warnings.append(f"{seq.name}: skipped {seq.num_single_frame_tracks} single-frame tracks")
    return SequenceRecords(records, len(samples), dropped, seq.num_single_frame_tracks, warnings)
