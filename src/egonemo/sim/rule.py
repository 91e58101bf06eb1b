"""The geometry-only rule: what the simulator's own routing says about a place, unobserved.

To know how much of a place's motion its layout explains, run the crowd model again on the
layout alone — new crowds with seeds no recording used, no LiDAR, no labels — and collect the
true velocities. A site map fitted to those (:func:`egonemo.yardsticks.fit_cell_map`) is the
best a model could do that knew the world's rules and the exact layout but had never seen the
test recording; scored on the recording, it says how much of the floor→ceiling gap geometry
alone explains (the rest is this recording's own crowd: who happened to come, and when).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egonemo.config import load_config
from egonemo.data.motion import MOTION_SAMPLE_DTYPE
from egonemo.errors import DataError
from egonemo.sim.crowd import draw_style
from egonemo.sim.navigation import build_grid
from egonemo.sim.world import (
    WORLD_CONFIG_FILE,
    SequenceSpec,
    SimulateConfig,
    location_layout,
    start_crowd,
)


def load_world_config(world_dir: str | Path) -> SimulateConfig:
    """The config a synthetic dataset folder was written with (its ``simulate.yaml``)."""
    path = Path(world_dir) / WORLD_CONFIG_FILE
    if not path.is_file():
        raise DataError(
            f"{path} not found: expected a dataset written by `egonemo simulate`, "
            "which leaves its config there"
        )
    return load_config(SimulateConfig, path)


def rule_samples(
    cfg: SimulateConfig,
    spec: SequenceSpec,
    runs: int = 2,
    duration_s: float = 120.0,
    sample_rate_hz: float = 3.0,
) -> np.ndarray:
    """True motion samples (``MOTION_SAMPLE_DTYPE``, world frame) of fresh crowds at a place.

    ``spec`` names the location (its layout and style are the recordings'); each run draws a
    new crowd and robot from ``SeedSequence(cfg.seed, spawn_key=(3, location, run))``.
    """
    layout, loc_rng = location_layout(cfg, spec)
    style = draw_style(layout, cfg.crowd, loc_rng)
    grid = build_grid(layout, cfg.crowd.body_radius_m, cfg.crowd.grid_resolution_m)
    dt = 1.0 / cfg.frame_rate_hz
    every = max(1, round(cfg.frame_rate_hz / sample_rate_hz))
    n_frames = max(1, round(duration_s * cfg.frame_rate_hz))
    rows: list[np.ndarray] = []
    for run in range(runs):
        ss = np.random.SeedSequence(cfg.seed, spawn_key=(3, spec.location_index, run))
        crowd_ss, robot_ss = ss.spawn(2)
        robot, robot_vel, crowd = start_crowd(
            cfg, layout, style, grid, n_frames, crowd_ss, robot_ss
        )
        for t in range(n_frames):
            if t > 0:
                crowd.step(dt, robot[t, :2], robot_vel[t])
            if t % every:
                continue
            now = crowd.frame()
            out = np.zeros(now.track_id.size, dtype=MOTION_SAMPLE_DTYPE)
            out["t_s"] = t * dt
            out["track_id"] = now.track_id + run * 1_000_000
            out["x"], out["y"] = now.xy[:, 0], now.xy[:, 1]
            out["speed_mps"] = np.linalg.norm(now.velocity, axis=1)
            out["heading_rad"] = np.arctan2(now.velocity[:, 1], now.velocity[:, 0]) % (2 * np.pi)
            rows.append(out)
    return np.concatenate(rows) if rows else np.zeros(0, dtype=MOTION_SAMPLE_DTYPE)
