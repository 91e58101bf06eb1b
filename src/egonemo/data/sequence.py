"""What every dataset reader produces: a :class:`Sequence` of scans, poses and tracked boxes.

JRDB (real or synthetic) and SiT differ only in how they find these on disk; everything
downstream (motion samples, scan records, the cache) sees this interface.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from pathlib import Path
from typing import NamedTuple

import numpy as np

from egonemo.data.motion import MotionConfig, motion_samples_from_tracks


class Boxes(NamedTuple):
    """Every annotated pedestrian box of a sequence (one row per box per label frame)."""

    t_s: np.ndarray
    """(B,) time of the label frame."""
    frame_id: np.ndarray
    """(B,) int64 label frame index."""
    track_id: np.ndarray
    """(B,) int64 per-sequence track id."""
    xy_world: np.ndarray
    """(B, 2) box centre in the world frame."""
    yaw_world: np.ndarray
    """(B,) box yaw in the world frame (only for footprints; its sign convention is uncertain)."""
    length_m: np.ndarray
    """(B,) extent along the box's own x."""
    width_m: np.ndarray
    """(B,) extent along the box's own y."""
    bottom_z_base: np.ndarray
    """(B,) height of the box bottom (``cz - h/2``) in its frame's base frame: a floor estimate."""

    @staticmethod
    def empty() -> Boxes:
        f, i = np.zeros(0), np.zeros(0, dtype=np.int64)
        return Boxes(f, i, i, np.zeros((0, 2)), f, f, f, f)


class Scan(NamedTuple):
    """One merged point cloud."""

    points: np.ndarray
    """(N, 4) float32 x, y, z, intensity in the base frame."""
    num_dropped: int
    """Non-finite points dropped while reading."""


class Sequence(ABC):
    """A recorded sequence: scans with poses, plus the pedestrians tracked around them.

    ``i`` indexes the frames that have a readable-looking cloud and a pose, in time order.
    """

    name: str
    """Sequence name as on disk (``bytes-cafe-2019-02-07_0``, ``Cafeteria_1``)."""
    dataset: str
    """``"jrdb"`` or ``"sit"``."""
    frame_ids: np.ndarray
    """(T,) int64 dataset frame index of each scan."""
    timestamps_s: np.ndarray
    """(T,) float64 time of each scan."""
    world_T_base: np.ndarray
    """(T, 4, 4) pose of each scan's base frame in the world (odometry) frame."""
    warnings: list[str]
    """Problems found while loading (skipped frames, missing odometry...), one line each."""

    def __init__(self, motion: MotionConfig | None = None) -> None:
        self.motion_config = motion or MotionConfig()
        self.num_single_frame_tracks = 0
        self._samples: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.frame_ids)

    @abstractmethod
    def read_scan(self, i: int) -> Scan:
        """The merged cloud of scan ``i``; raises ``DataError`` naming the file if unreadable."""

    @abstractmethod
    def boxes(self) -> Boxes:
        """All annotated pedestrian boxes of the sequence (empty without labels)."""

    @abstractmethod
    def source_files(self) -> list[Path]:
        """Every file this sequence is read from (for cache stamps)."""

    def scan(self, i: int) -> np.ndarray:
        """(N, 4) float32 x, y, z, intensity of scan ``i`` in its base frame."""
        return self.read_scan(i).points

    def motion_samples(self) -> np.ndarray:
        """All motion samples of the sequence in the world frame (``MOTION_SAMPLE_DTYPE``)."""
        if self._samples is None:
            b = self.boxes()
            result = motion_samples_from_tracks(b.t_s, b.track_id, b.xy_world, self.motion_config)
            self._samples = result.samples
            self.num_single_frame_tracks = result.num_single_frame_tracks
        return self._samples


class FirstPart(Sequence):
    """The first ``fraction`` of a sequence's time span: its scans and boxes up to the cut.

    The paper's reduced-data experiment ("shorter durations") trains on the first half of each
    training sequence; a preprocess with ``source.duration_fraction=0.5`` reads every sequence
    through this view, so the records' targets hold only the motion seen before the cut.
    """

    def __init__(self, seq: Sequence, fraction: float) -> None:
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"fraction must be in (0, 1], got {fraction}")
        super().__init__(seq.motion_config)
        self._seq = seq
        self.name, self.dataset, self.warnings = seq.name, seq.dataset, seq.warnings
        t = seq.timestamps_s
        self.cut_s = float(t[0] + fraction * (t[-1] - t[0])) if len(t) else math.inf
        """Scans and boxes at or before this time are kept."""
        self._index = np.flatnonzero(t <= self.cut_s + 1e-9)
        self.frame_ids = seq.frame_ids[self._index]
        self.timestamps_s = t[self._index]
        self.world_T_base = seq.world_T_base[self._index]

    def read_scan(self, i: int) -> Scan:
        return self._seq.read_scan(int(self._index[i]))

    def boxes(self) -> Boxes:
        b = self._seq.boxes()
        keep = b.t_s <= self.cut_s + 1e-9
        return Boxes(*(np.asarray(a)[keep] for a in b))

    def source_files(self) -> list[Path]:
        return self._seq.source_files()
