"""Trajectory prediction on dataset sequences: tracks from the labels, maps from the scans.

For each test sequence the pedestrians' tracks (label boxes in the world frame, 15 Hz) are cut
into evaluation windows (:func:`~egonemo.predict.tracks.make_windows`: 3 fps, up to 7 observed
steps). A window's map is estimated from the scan nearest in time to its last observed step
and lives in that scan's base frame; :class:`SequenceMaps` hands it out with the pose taking
world coordinates into it, and caches one field per scan.

Windows of all sequences are scored together. Their times are shifted so that each sequence
occupies its own block of ``SEQUENCE_TIME_BLOCK_S`` seconds, starting at the earlier of its
first scan and its first window (a window before the first readable scan gets that scan's
map, never the previous sequence's), which lets the one map provider
of :func:`~egonemo.predict.evaluate.evaluate` tell sequences apart by time alone.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from egonemo.data.preprocess import SourceConfig, find_sequences
from egonemo.data.sequence import Sequence as DataSequence
from egonemo.data.splits import in_split
from egonemo.errors import DataError
from egonemo.field import MoDField
from egonemo.geometry import invert, transform_points
from egonemo.predict.evaluate import EvaluationResult, MethodConfig, WindowMap, evaluate
from egonemo.predict.tracks import WindowConfig, WindowCounts, Windows, make_windows

SEQUENCE_TIME_BLOCK_S = 1.0e6
"""Time span reserved for each sequence when windows of several are pooled."""

FieldOfScan = Callable[[np.ndarray], MoDField]
"""Points ``(N, 4)`` of one scan (its base frame) → the map estimated from it."""


class SequenceMaps:
    """The map for a time in one sequence: from the scan nearest in time, cached per scan."""

    def __init__(self, seq: DataSequence, field_of_scan: FieldOfScan) -> None:
        if len(seq) == 0:
            raise DataError(f"sequence {seq.name}: no scans to estimate maps from")
        self.seq = seq
        self.field_of_scan = field_of_scan
        self._cache: dict[int, MoDField] = {}

    def scan_index(self, t_s: float) -> int:
        """Index of the scan nearest in time to ``t_s``."""
        return int(np.argmin(np.abs(self.seq.timestamps_s - t_s)))

    def __call__(self, t_s: float) -> WindowMap:
        i = self.scan_index(t_s)
        if i not in self._cache:
            self._cache[i] = self.field_of_scan(self.seq.scan(i))
        return WindowMap(self._cache[i], invert(self.seq.world_T_base[i]))


class PooledWindows(NamedTuple):
    """Windows of several sequences with their map provider."""

    windows: Windows
    counts: list[WindowCounts]
    map_for: Callable[[float], WindowMap | MoDField]
    sequences: list[str]
    outside_map: int = 0
    """Windows dropped because the pedestrian's current position lies outside its map."""


def in_map_frame(map_T_tracks: np.ndarray | None, xy: np.ndarray) -> np.ndarray:
    """Track positions ``(..., 2)`` in a map's frame; NaN padding stays NaN."""
    if map_T_tracks is None:
        return xy
    moved = transform_points(map_T_tracks, np.nan_to_num(xy, nan=0.0))
    return np.where(np.isnan(xy), np.nan, moved)


def inside_map(pooled: PooledWindows) -> np.ndarray:
    """``(W,)`` bool: whether each window's current position lies in its map's support."""
    w = pooled.windows
    keep = np.zeros(len(w.t_now_s), dtype=bool)
    for t in np.unique(w.t_now_s):
        rows = np.flatnonzero(w.t_now_s == t)
        entry = pooled.map_for(float(t))
        field, pose = (
            (entry.field, entry.map_T_tracks) if isinstance(entry, WindowMap) else (entry, None)
        )
        xy = in_map_frame(pose, w.observed_xy[rows, -1])
        keep[rows] = np.asarray(field.contains(xy), dtype=bool)
    return keep


def sequence_windows(seq: DataSequence, cfg: WindowConfig) -> tuple[Windows, WindowCounts]:
    """Evaluation windows of a sequence's tracks, in the world frame, at epoch times."""
    boxes = seq.boxes()
    return make_windows(boxes.t_s, boxes.track_id, boxes.xy_world[:, 0], boxes.xy_world[:, 1], cfg)


def pool_windows(
    sequences: Sequence[DataSequence],
    field_of_scan: FieldOfScan | None,
    cfg: WindowConfig,
    fixed_field: MoDField | None = None,
) -> PooledWindows:
    """Windows of every sequence, with maps from ``field_of_scan`` (or one ``fixed_field``)."""
    parts: list[Windows] = []
    counts: list[WindowCounts] = []
    providers: list[Callable[[float], WindowMap | MoDField]] = []
    starts: list[float] = []
    for block, seq in enumerate(sequences):
        windows, count = sequence_windows(seq, cfg)
        counts.append(count)
        # The block starts at the earlier of the first scan and the first window: labels may
        # begin before the first readable scan, and a time before the block's start would
        # fall into the previous sequence's block (its scans and poses).
        times = np.concatenate([seq.timestamps_s[:1], windows.t_now_s])
        start = float(times.min()) if len(times) else 0.0
        if len(times) and float(times.max()) - start >= SEQUENCE_TIME_BLOCK_S:
            raise DataError(
                f"sequence {seq.name}: its scans and tracks span "
                f"{float(times.max()) - start:.0f} s, more than the "
                f"{SEQUENCE_TIME_BLOCK_S:.0f} s a pooled sequence may span"
            )
        starts.append(start)
        shift = block * SEQUENCE_TIME_BLOCK_S - start
        parts.append(windows._replace(t_now_s=windows.t_now_s + shift))
        if field_of_scan is not None:
            providers.append(SequenceMaps(seq, field_of_scan))
        else:
            providers.append(_Fixed(fixed_field if fixed_field is not None else _NO_MAP))

    def map_for(t: float) -> WindowMap | MoDField:
        block = int(t // SEQUENCE_TIME_BLOCK_S)
        return providers[block](t - block * SEQUENCE_TIME_BLOCK_S + starts[block])

    pooled = (
        Windows(*(np.concatenate([getattr(w, f) for w in parts]) for f in Windows._fields))
        if parts
        else None
    )
    if pooled is None:
        raise DataError("no sequences to predict on")
    return PooledWindows(pooled, counts, map_for, [s.name for s in sequences])


def open_split(data: Path, split: str) -> list[DataSequence]:
    """The sequences of ``split`` (``test_unknown``, ``test_known``, ``train``) under ``data``."""
    if not Path(data).exists():
        raise DataError(f"--data {data} does not exist")
    tasks = [t for t in find_sequences(Path(data), SourceConfig()) if in_split(t.split, split)]
    if not tasks:
        raise DataError(f"{data}: no sequences in split {split!r}")
    from egonemo.data.preprocess import PreprocessConfig

    cfg = PreprocessConfig()
    return [t.open(cfg) for t in tasks]


def predict_on_sequences(
    sequences: Sequence[DataSequence],
    methods: Sequence[str],
    horizons: Sequence[int],
    field_of_scan: FieldOfScan | None = None,
    fixed_field: MoDField | None = None,
    windows: WindowConfig | None = None,
    method: MethodConfig | None = None,
) -> tuple[list[EvaluationResult], PooledWindows]:
    """ADE/FDE of each method on every window of the sequences."""
    wcfg = windows or WindowConfig()
    pooled = pool_windows(sequences, field_of_scan, wcfg, fixed_field)
    if field_of_scan is not None or fixed_field is not None:
        # Only pedestrians the map covers are predicted: a window starting outside the crop
        # (or beyond every CLiFF location) would only measure the fallback. Counted, not hidden.
        keep = inside_map(pooled)
        pooled = pooled._replace(
            windows=Windows(*(np.asarray(a)[keep] for a in pooled.windows)),
            outside_map=int((~keep).sum()),
        )
    if len(pooled.windows.track_id) == 0:
        raise DataError(f"no track of {', '.join(pooled.sequences)} is long enough for a window")
    dt_s = 1.0 / wcfg.fps
    results = [
        evaluate(pooled.windows, pooled.map_for, name, horizons, dt_s, method) for name in methods
    ]
    return results, pooled


class _Fixed:
    """The same map at every time."""

    def __init__(self, field: MoDField) -> None:
        self.field = field

    def __call__(self, t_s: float) -> MoDField:
        return self.field


class _NoMap:
    """A map with no support anywhere (for map-free methods such as CVM)."""

    def query(self, xy: object) -> object:
        raise DataError("this method needs a map: pass --checkpoint or --cliff-map")

    def log_prob(self, *args: object, **kwargs: object) -> np.ndarray:
        raise DataError("this method needs a map: pass --checkpoint or --cliff-map")

    def contains(self, xy: object) -> np.ndarray:
        return np.zeros(len(np.asarray(xy).reshape(-1, 2)), dtype=bool)


_NO_MAP: MoDField = _NoMap()  # type: ignore[assignment]
