"""Evaluation windows from raw tracks: resample to a fixed rate, cut observed/future pairs.

Raw tracks are rows ``(t_s, track_id, x, y)`` at whatever rate the annotations have (JRDB's
are ~7.5 Hz after its own resampling, ATC's irregular). Each track is split where two
consecutive samples are more than ``max_gap_s`` apart (interpolating across an occlusion
would invent a straight walk), then linearly interpolated onto one global time grid
``t_origin + n / fps`` shared by all tracks, so the windows that end at the same grid time can
share one map (the scan at that time). From each segment, windows are cut every
``stride_steps``: ``max_observed_steps`` observed positions ending at the current step and
the next ``future_steps`` true positions (NaN-padded at the end when it stops earlier; the
metrics leave such a window unscored at the horizons it does not reach, and count it). The
first window of a segment ends at its ``min_observed_steps``-th position, by default
``max_observed_steps``, so every window has the full history; a smaller
``min_observed_steps`` also cuts earlier windows, NaN-padded at the start (with 2, every
segment's first window would hold 2 observed positions of 7). Nothing is dropped silently:
:class:`WindowCounts` says how many tracks were too short to give any window and how many
windows have a future shorter than ``future_steps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class WindowConfig:
    """How tracks become evaluation windows."""

    fps: float = 3.0
    """Rate of the resampled tracks, Hz (the paper: 3 fps, Δt = 0.333 s)."""
    max_observed_steps: int = 7
    """Observed positions per window, at most (the last is the current position)."""
    min_observed_steps: int | None = None
    """Observed positions per window, at least: a segment's first window ends at its
    ``min_observed_steps``-th position. None (default): ``max_observed_steps``, so every
    window has the full history. 2 (one velocity) cuts windows as soon as possible."""
    future_steps: int = 96
    """True future positions kept per window: the largest horizon evaluated."""
    min_future_steps: int = 1
    """Windows with fewer true future positions are not cut."""
    stride_steps: int = 12
    """Grid steps between the current steps of consecutive windows of one track."""
    max_gap_s: float = 1.0
    """Tracks are split where consecutive samples are further apart than this, seconds."""


class Windows(NamedTuple):
    """W evaluation windows."""

    observed_xy: np.ndarray
    """(W, max_observed_steps, 2) observed positions, oldest first, NaN-padded at the start."""
    future_xy: np.ndarray
    """(W, future_steps, 2) true positions at steps 1.., NaN-padded at the end."""
    track_id: np.ndarray
    """(W,) the track of each window."""
    t_now_s: np.ndarray
    """(W,) time of the current (last observed) position, seconds."""
    num_observed: np.ndarray
    """(W,) finite observed positions."""
    num_future: np.ndarray
    """(W,) finite future positions."""


@dataclass(frozen=True)
class WindowCounts:
    """What happened to the tracks on the way to windows."""

    tracks: int
    """Distinct track ids in the input."""
    segments: int
    """Pieces after splitting tracks at gaps longer than ``max_gap_s``."""
    tracks_too_short: int
    """Tracks none of whose segments is long enough for one window."""
    windows: int
    """Windows cut."""
    windows_short_future: int
    """Windows whose true future is shorter than ``future_steps`` (unscored at longer horizons)."""


def resample_track(
    t_s: np.ndarray, xy: np.ndarray, fps: float, t_origin_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of one gap-free track onto the grid ``t_origin_s + n / fps``.

    Returns the grid times inside ``[t_s[0], t_s[-1]]`` and the positions there ``(N, 2)``.
    """
    first = int(np.ceil((t_s[0] - t_origin_s) * fps - 1e-9))
    last = int(np.floor((t_s[-1] - t_origin_s) * fps + 1e-9))
    grid = t_origin_s + np.arange(first, last + 1) / fps
    pos = np.stack([np.interp(grid, t_s, xy[:, 0]), np.interp(grid, t_s, xy[:, 1])], -1)
    return grid, pos


def make_windows(
    t_s: npt.ArrayLike,
    track_id: npt.ArrayLike,
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    config: WindowConfig | None = None,
    t_origin_s: float | None = None,
) -> tuple[Windows, WindowCounts]:
    """Evaluation windows from raw track rows ``(N,)`` each (see the module docstring).

    ``t_origin_s`` anchors the resampling grid (default: the earliest time in the input).
    """
    cfg = config or WindowConfig()
    t = np.asarray(t_s, dtype=float)
    ids = np.asarray(track_id)
    pos = np.stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)], -1)
    if not (t.shape == ids.shape == pos.shape[:1]) or t.ndim != 1:
        raise ValueError("t_s, track_id, x and y must be 1-D arrays of the same length")
    finite = np.isfinite(t) & np.isfinite(pos).all(axis=1)
    if not finite.all():
        row = int(np.flatnonzero(~finite)[0])
        raise ValueError(
            f"track rows must have finite t_s, x and y; row {row} (track {ids[row]}) has "
            f"t_s={t[row]}, x={pos[row, 0]}, y={pos[row, 1]} ({int((~finite).sum())} such rows)"
        )
    if not (math.isfinite(cfg.fps) and cfg.fps > 0 and cfg.max_gap_s > 0):
        raise ValueError(f"need a finite fps > 0 and max_gap_s > 0, got {cfg.fps}, {cfg.max_gap_s}")
    min_obs = cfg.max_observed_steps if cfg.min_observed_steps is None else cfg.min_observed_steps
    if not 1 <= min_obs <= cfg.max_observed_steps:
        raise ValueError(
            "WindowConfig needs 1 <= min_observed_steps <= max_observed_steps, got "
            f"min_observed_steps={cfg.min_observed_steps}, "
            f"max_observed_steps={cfg.max_observed_steps}"
        )
    origin = float(t.min()) if t_origin_s is None and t.size else float(t_origin_s or 0.0)
    n_obs, n_fut = cfg.max_observed_steps, cfg.future_steps
    obs_list, fut_list, id_list, now_list = [], [], [], []
    unique_ids = np.unique(ids)
    segments = too_short = 0
    for tid in unique_ids:
        rows = np.flatnonzero(ids == tid)
        rows = rows[np.argsort(t[rows], kind="stable")]
        tt, pp = t[rows], pos[rows]
        keep = np.concatenate([[True], np.diff(tt) > 0])  # drop duplicate timestamps
        tt, pp = tt[keep], pp[keep]
        cuts = np.flatnonzero(np.diff(tt) > cfg.max_gap_s) + 1
        gave_window = False
        for seg_t, seg_p in zip(np.split(tt, cuts), np.split(pp, cuts), strict=True):
            segments += 1
            grid, rs = resample_track(seg_t, seg_p, cfg.fps, origin)
            n = len(grid)
            currents = range(min_obs - 1, n - cfg.min_future_steps, cfg.stride_steps)
            for c in currents:
                o = np.full((n_obs, 2), np.nan)
                lo = max(0, c - n_obs + 1)
                o[n_obs - (c - lo + 1) :] = rs[lo : c + 1]
                f = np.full((n_fut, 2), np.nan)
                hi = min(n, c + 1 + n_fut)
                f[: hi - c - 1] = rs[c + 1 : hi]
                obs_list.append(o)
                fut_list.append(f)
                id_list.append(tid)
                now_list.append(grid[c])
                gave_window = True
        too_short += not gave_window
    if obs_list:
        observed, future = np.stack(obs_list), np.stack(fut_list)
    else:
        observed, future = np.zeros((0, n_obs, 2)), np.zeros((0, n_fut, 2))
    num_future = np.isfinite(future).all(-1).sum(-1)
    windows = Windows(
        observed,
        future,
        np.asarray(id_list, dtype=ids.dtype),
        np.asarray(now_list, dtype=float),
        np.isfinite(observed).all(-1).sum(-1),
        num_future,
    )
    counts = WindowCounts(
        tracks=len(unique_ids),
        segments=segments,
        tracks_too_short=too_short,
        windows=len(obs_list),
        windows_short_future=int((num_future < n_fut).sum()),
    )
    return windows, counts


def busiest_scene(windows: Windows, max_windows: int = 8) -> np.ndarray:
    """Indices of up to ``max_windows`` windows that end at the time most windows share.

    The windows of one scene are predicted on one map, which is what a predictions plot shows.
    Ties go to the earliest time; within the time, windows keep their order.
    """
    if len(windows.t_now_s) == 0:
        return np.zeros(0, dtype=int)
    times, counts = np.unique(windows.t_now_s, return_counts=True)
    busiest = times[np.argmax(counts)]
    return np.flatnonzero(windows.t_now_s == busiest)[:max_windows]
