"""Motion samples: tracked positions in the world frame turned into (position, speed, heading).

A track's world positions are lightly smoothed (a centred moving average over
``smoothing_window_s``), velocities are finite differences of the smoothed positions across
``velocity_window_s`` (one-sided at the ends of a track), headings come from the velocity
(never from a box's ``rot_z``, whose convention differs between sources), and samples are kept
at ``sample_rate_hz`` per track. A track is cut where it has a gap longer than ``max_gap_s``;
pieces with a single frame give no velocity and are skipped (and counted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from egonemo.config import ConfigError
from egonemo.geometry import wrap_angle

MOTION_SAMPLE_DTYPE = np.dtype(
    [
        ("t_s", "f8"),
        ("track_id", "i8"),
        ("x", "f8"),
        ("y", "f8"),
        ("speed_mps", "f8"),
        ("heading_rad", "f8"),
    ]
)
"""Fields of ``seq.motion_samples()``: time, track, world position (m), speed, world heading."""


@dataclass(frozen=True)
class MotionConfig:
    """How tracks become motion samples."""

    velocity_window_s: float = 0.4
    """Time span of the finite difference (centred; ±0.2 s is ±3 frames at 15 Hz)."""
    smoothing_window_s: float = 0.2
    """Span of the centred moving average applied to positions first (0 turns it off)."""
    sample_rate_hz: float = 3.0
    """Samples kept per second of each track (the labels run at ~15 Hz)."""
    max_gap_s: float = 0.5
    """A track is split where consecutive observations are further apart than this."""

    def __post_init__(self) -> None:
        rules = {  # field: (smallest allowed, whether it may equal it, whether +inf is allowed)
            "velocity_window_s": (0.0, False, False),
            "smoothing_window_s": (0.0, True, False),
            "sample_rate_hz": (0.0, False, False),
            "max_gap_s": (0.0, False, True),  # inf: never cut a track
        }
        for name, (low, closed, inf_ok) in rules.items():
            value = getattr(self, name)
            number = isinstance(value, int | float) and not isinstance(value, bool)
            ok = number and not math.isnan(value) and (value >= low if closed else value > low)
            if ok and math.isinf(value) and not inf_ok:
                ok = False
            if not ok:
                bound = f"{'>=' if closed else '>'} {low:g}"
                allowed = (
                    f"a number {bound} (inf allowed)" if inf_ok else f"a finite number {bound}"
                )
                raise ConfigError(f"MotionConfig.{name} is {value!r}; expected {allowed}")


class MotionResult(NamedTuple):
    """Motion samples and what was left out."""

    samples: np.ndarray
    """Structured array of :data:`MOTION_SAMPLE_DTYPE`."""
    num_single_frame_tracks: int
    """Track pieces with only one observation (no velocity; skipped)."""


def motion_samples_from_tracks(
    t_s: np.ndarray, track_id: np.ndarray, xy_world: np.ndarray, cfg: MotionConfig
) -> MotionResult:
    """Motion samples from observations ``t_s (B,)``, ``track_id (B,)``, ``xy_world (B, 2)``."""
    t_s = np.asarray(t_s, dtype=float)
    track_id = np.asarray(track_id, dtype=np.int64)
    xy = np.asarray(xy_world, dtype=float)
    if len(t_s) == 0:
        return MotionResult(np.zeros(0, MOTION_SAMPLE_DTYPE), 0)
    order = np.lexsort((t_s, track_id))
    t_s, track_id, xy = t_s[order], track_id[order], xy[order]
    # A new piece starts at every new track and at every gap.
    new_piece = np.ones(len(t_s), dtype=bool)
    if len(t_s) > 1:
        new_piece[1:] = (track_id[1:] != track_id[:-1]) | (np.diff(t_s) > cfg.max_gap_s)
    starts = np.flatnonzero(new_piece)
    ends = np.append(starts[1:], len(t_s))
    pieces: list[np.ndarray] = []
    singles = 0
    for a, b in zip(starts, ends, strict=True):
        if b - a < 2:
            singles += 1
            continue
        pieces.append(_piece_samples(t_s[a:b], int(track_id[a]), xy[a:b], cfg))
    samples = np.concatenate(pieces) if pieces else np.zeros(0, MOTION_SAMPLE_DTYPE)
    return MotionResult(samples, singles)


def _window_bounds(t: np.ndarray, half_s: float) -> tuple[np.ndarray, np.ndarray]:
    """For each time, the first and last index within ``±half_s`` (times sorted)."""
    eps = 1e-9
    lo = np.searchsorted(t, t - half_s - eps, side="left")
    hi = np.searchsorted(t, t + half_s + eps, side="right") - 1
    return lo, hi


def _piece_samples(t: np.ndarray, track: int, xy: np.ndarray, cfg: MotionConfig) -> np.ndarray:
    if cfg.smoothing_window_s > 0:
        lo, hi = _window_bounds(t, cfg.smoothing_window_s / 2)
        # Shrink the window symmetrically near the ends, so a straight walk stays unbiased.
        idx = np.arange(len(t))
        half = np.minimum(idx - lo, hi - idx)
        lo, hi = idx - half, idx + half
        csum = np.vstack([np.zeros((1, 2)), np.cumsum(xy, axis=0)])
        smooth = (csum[hi + 1] - csum[lo]) / (hi - lo + 1)[:, None]
    else:
        smooth = xy
    lo, hi = _window_bounds(t, cfg.velocity_window_s / 2)
    # At least one step on each side where the window holds only the sample itself.
    hi = np.maximum(hi, np.minimum(np.arange(len(t)) + 1, len(t) - 1))
    lo = np.minimum(lo, np.maximum(np.arange(len(t)) - 1, 0))
    dt = t[hi] - t[lo]
    valid = dt > 0
    vel = np.zeros_like(xy)
    vel[valid] = (smooth[hi[valid]] - smooth[lo[valid]]) / dt[valid, None]
    keep = _subsample(t, 1.0 / cfg.sample_rate_hz) & valid
    out = np.zeros(int(keep.sum()), MOTION_SAMPLE_DTYPE)
    out["t_s"] = t[keep]
    out["track_id"] = track
    out["x"], out["y"] = xy[keep, 0], xy[keep, 1]
    v = vel[keep]
    out["speed_mps"] = np.hypot(v[:, 0], v[:, 1])
    out["heading_rad"] = wrap_angle(np.arctan2(v[:, 1], v[:, 0]))
    return out


def _subsample(t: np.ndarray, period_s: float) -> np.ndarray:
    """Keep the first sample, then each next one at least ``period_s`` after the last kept."""
    keep = np.zeros(len(t), dtype=bool)
    last = -np.inf
    tolerance = 1e-3 * period_s  # timestamps jitter; 15 Hz / 5 must still keep every 5th frame
    for i, when in enumerate(t):
        if when - last >= period_s - tolerance:
            keep[i] = True
            last = when
    return keep
