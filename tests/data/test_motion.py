from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from egonemo.config import ConfigError
from egonemo.data.jrdb import load_sequence
from egonemo.data.motion import MotionConfig, motion_samples_from_tracks
from egonemo.geometry import invert, pose_from_xy_yaw, transform_points

from .jrdb_fixture import JrdbFixture

DT = 1 / 15
FRAMES = 60


def _robot_pose(f: int) -> np.ndarray:
    # Drives a curve: 1.2 m/s forward while turning at 0.4 rad/s.
    t = f * DT
    return pose_from_xy_yaw(
        2.0 * math.sin(0.4 * t) / 0.4 * 1.2 / 2.0, 1.2 * (1 - math.cos(0.4 * t)), 0.4 * t
    )


def _sequence(tmp_path: Path, world_xy: dict[int, np.ndarray]) -> JrdbFixture:
    """Boxes of track 1 at world positions ``world_xy[f]``, seen from the moving robot."""
    poses = {f: _robot_pose(f) for f in range(FRAMES)}
    boxes = {}
    for f, xy in world_xy.items():
        base = transform_points(invert(poses[f]), np.array([[xy[0], xy[1], 0.0]]))[0]
        boxes[f] = [(1, (base[0], base[1], -0.2, 0.5, 0.5, 1.7, 0.0))]
    fx = JrdbFixture(frame_ids=[0, 20, 40], world_T_base=poses, dt_s=DT, boxes=boxes)
    fx.write(tmp_path)
    return fx


def test_static_pedestrian_from_moving_robot_has_zero_speed(tmp_path: Path) -> None:
    fx = _sequence(tmp_path, {f: np.array([4.0, -2.0]) for f in range(FRAMES)})
    samples = load_sequence(tmp_path, fx.name).motion_samples()
    assert len(samples) == 12  # 60 frames at 15 Hz = 4 s, 3 samples per second
    np.testing.assert_allclose(samples["speed_mps"], 0.0, atol=1e-6)
    np.testing.assert_allclose(samples["x"], 4.0, atol=1e-9)
    np.testing.assert_allclose(samples["y"], -2.0, atol=1e-9)


def test_walking_pedestrian_has_true_speed_and_heading(tmp_path: Path) -> None:
    v = np.array([-0.9, 0.6])  # heading in the second quadrant, 1.0817 m/s
    fx = _sequence(tmp_path, {f: np.array([1.0, 3.0]) + v * f * DT for f in range(FRAMES)})
    samples = load_sequence(tmp_path, fx.name).motion_samples()
    np.testing.assert_allclose(samples["speed_mps"], math.hypot(*v), atol=1e-6)
    np.testing.assert_allclose(samples["heading_rad"], math.atan2(0.6, -0.9), atol=1e-6)
    np.testing.assert_allclose(np.diff(samples["t_s"]), 5 * DT, atol=1e-6)


def test_single_frame_tracks_and_gaps_skipped_and_counted() -> None:
    t = np.array([0.0, 0.1, 0.2, 5.0, 9.0, 9.1])
    track = np.array([1, 1, 1, 1, 2, 2])
    xy = np.array([[0, 0], [0.1, 0], [0.2, 0], [9, 9], [0, 0], [0, 0.2]], dtype=float)
    result = motion_samples_from_tracks(t, track, xy, MotionConfig(sample_rate_hz=100))
    # Track 1 is cut at its 4.8 s gap: frames 0-2 keep, the lone frame at 5 s is skipped.
    assert result.num_single_frame_tracks == 1
    assert result.samples["track_id"].tolist() == [1, 1, 1, 2, 2]
    np.testing.assert_allclose(result.samples["speed_mps"], [1, 1, 1, 2, 2], atol=1e-9)
    np.testing.assert_allclose(result.samples["heading_rad"][-1], math.pi / 2)


def test_smoothing_does_not_bias_a_straight_walk_but_damps_jitter() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(150) / 15
    xy = np.column_stack([1.3 * t, np.zeros_like(t)]) + rng.normal(0, 0.02, (150, 2))
    raw = motion_samples_from_tracks(
        t, np.zeros(150, int), xy, MotionConfig(smoothing_window_s=0, velocity_window_s=0.1)
    )
    smooth = motion_samples_from_tracks(t, np.zeros(150, int), xy, MotionConfig())
    assert np.mean(smooth.samples["speed_mps"]) == pytest.approx(1.3, abs=0.03)
    assert np.std(smooth.samples["speed_mps"]) < 0.5 * np.std(raw.samples["speed_mps"])


def test_no_tracks_gives_no_samples() -> None:
    result = motion_samples_from_tracks(
        np.zeros(0), np.zeros(0, int), np.zeros((0, 2)), MotionConfig()
    )
    assert len(result.samples) == 0 and result.num_single_frame_tracks == 0


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("sample_rate_hz", math.nan, "a finite number > 0"),
        ("sample_rate_hz", 0.0, "a finite number > 0"),
        ("velocity_window_s", math.inf, "a finite number > 0"),
        ("smoothing_window_s", -0.1, "a finite number >= 0"),
        ("max_gap_s", math.nan, "a number > 0 \\(inf allowed\\)"),
    ],
    ids=["nan-rate", "zero-rate", "inf-window", "negative-smoothing", "nan-gap"],
)
def test_motion_config_rejects_values_naming_field_and_range(
    field: str, value: float, allowed: str
) -> None:
    with pytest.raises(ConfigError, match=rf"MotionConfig\.{field} is {value}; expected {allowed}"):
        MotionConfig(**{field: value})


def test_motion_config_inf_gap_never_cuts_a_track() -> None:
    t = np.array([0.0, 0.1, 10.0, 10.1])
    xy = np.column_stack([t, np.zeros(4)])
    result = motion_samples_from_tracks(t, np.zeros(4, int), xy, MotionConfig(max_gap_s=math.inf))
    assert result.num_single_frame_tracks == 0 and len(result.samples) >= 2
