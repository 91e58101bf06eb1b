"""The geometry-only rule: what the simulator's own routing says about a place, unobserved.

To know how much of a place's motion its layout explains, run the crowd model again on the
layout alone — new crowds with seeds no recording used, no LiDAR, no labels — and collect the
true velocities. A site map fitted to those (:func:`egonemo.yardsticks.fit_cell_map`) is the
best a model could do that knew the world's rules and the exact layout but had never seen the
test recording; scored on the recording, it says how much of the floor→ceiling gap geometry
alone explains (the rest is this recording's own crowd: who happened to come, and when).

It knows the layout **and nothing else**: each run redraws what a scan cannot show (the
place's destination weights, its convention and how many follow it, its trips between spots:
:func:`egonemo.sim.crowd.draw_style`; the direction of traffic is drawn per run by the crowd),
from ``SeedSequence(cfg.seed, spawn_key=(3, location, run))``, which no recording uses. Pass
``crowd_config`` to draw them from another distribution than the world's own (the oracle of a world
recorded with one convention draws the convention as a model trained on all of them must).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from egonemo.config import load_config
from egonemo.data.motion import MOTION_SAMPLE_DTYPE
from egonemo.errors import DataError
from egonemo.sim.crowd import CrowdConfig, draw_style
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
    duration_s: float | None = None,
    sample_rate_hz: float = 3.0,
    first_run: int = 0,
    crowd_config: CrowdConfig | None = None,
) -> np.ndarray:
    """True motion samples (``MOTION_SAMPLE_DTYPE``, world frame) of fresh crowds at a place.

    ``spec`` names the location (its layout is the recordings'); runs ``first_run`` …
    ``first_run + runs − 1`` each draw a new style, crowd and robot (see the module docstring),
    last ``duration_s`` (default: the recordings' own) after the world's warm-up, and draw from
    ``crowd_config`` (default: the world's crowd config). Runs are independent, so batches
    of runs pooled give the samples of one call with all of them.
    """
    crowd_cfg = crowd_config or cfg.crowd
    run_cfg = replace(cfg, crowd=crowd_cfg)
    layout, _ = location_layout(cfg, spec)
    grid = build_grid(layout, crowd_cfg.body_radius_m, crowd_cfg.grid_resolution_m)
    dt = 1.0 / cfg.frame_rate_hz
    every = max(1, round(cfg.frame_rate_hz / sample_rate_hz))
    n_frames = max(1, round((duration_s or cfg.duration_s) * cfg.frame_rate_hz))
    rows: list[np.ndarray] = []
    for run in range(first_run, first_run + runs):
        ss = np.random.SeedSequence(cfg.seed, spawn_key=(3, spec.location_index, run))
        style_ss, crowd_ss, robot_ss = ss.spawn(3)
        style = draw_style(layout, crowd_cfg, np.random.default_rng(style_ss))
        robot, robot_vel, crowd = start_crowd(
            run_cfg, layout, style, grid, n_frames, crowd_ss, robot_ss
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
