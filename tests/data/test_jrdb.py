from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import egonemo
from egonemo.data.jrdb import load_sequence
from egonemo.errors import DataError
from egonemo.geometry import pose_from_xy_yaw

from .jrdb_fixture import DEFAULTS_YAML, JrdbFixture, write_pcd


def _write_raw_sensor_frame(root: Path, name: str, upper: np.ndarray, lower: np.ndarray) -> None:
    """One frame whose clouds are given in each LiDAR's own frame (no fixture inversion)."""
    (root / "calibration").mkdir(parents=True)
    (root / "calibration" / "defaults.yaml").write_text(DEFAULTS_YAML)
    write_pcd(root / "pointclouds" / "upper_velodyne" / name / "000000.pcd", upper, "ascii")
    write_pcd(root / "pointclouds" / "lower_velodyne" / name / "000000.pcd", lower)
    ts = root / "timestamps" / name
    ts.mkdir(parents=True)
    clouds = [
        {"name": "upper_velodyne", "url": "/x/upper_velodyne/s/000000.pcd", "timestamp": 1.0},
        {"name": "lower_velodyne", "url": "/x/lower_velodyne/s/000000.pcd", "timestamp": 1.0},
    ]
    frames = {"data": [{"frame_id": "000000", "timestamp": 1.0, "pointclouds": clouds}]}
    (ts / "frames_pc.json").write_text(json.dumps(frames))
    (root / "odometry").mkdir()
    odo = {
        "000000.pcd": {
            "position": {"x": 0, "y": 0, "z": 0},
            "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
        }
    }
    (root / "odometry" / f"{name}.json").write_text(json.dumps({"odometry": odo}))


def test_calibration_merge_of_a_point_on_each_sensor(tmp_path: Path) -> None:
    # Real defaults.yaml: subtract the translation, then rotate by yaw.
    root = tmp_path / "train_dataset"
    upper = np.array([[1.0, 0.0, 0.0, 7.0]] * 3, dtype=np.float32)
    lower = np.array([[2.0, 0.0, 0.5, 9.0]] * 3, dtype=np.float32)
    _write_raw_sensor_frame(root, "s", upper, lower)
    seq = egonemo.load_sequence(tmp_path, "s")
    pts = seq.scan(0)
    c, s = math.cos(0.085), math.sin(0.085)
    # upper: (1, 0, 0) - (0, 0, -0.33529) = (1, 0, 0.33529), then rotated by 0.085 rad.
    np.testing.assert_allclose(pts[0], [c, s, 0.33529, 7.0], atol=1e-5)
    # lower: (2, 0, 0.5) - (0, 0, 0.13511) = (2, 0, 0.36489).
    np.testing.assert_allclose(pts[3], [2.0, 0.0, 0.36489, 9.0], atol=1e-5)
    # The two sensors' mounting heights differ by 0.47 m (not 0.95 m: the sign pitfall).
    assert pytest.approx(0.4704) == 0.33529 - (-0.13511)


def _moving_robot_fixture(**kw: object) -> JrdbFixture:
    # Robot drives along +x at 1 m/s and turns at 0.3 rad/s; odometry for every frame 0..40,
    # clouds only at 0, 20, 40 (the synthetic world's pattern).
    dt = 1 / 15
    poses = {f: pose_from_xy_yaw(f * dt, 0.0, 0.3 * f * dt) for f in range(41)}
    fx = JrdbFixture(frame_ids=[0, 20, 40], world_T_base=poses, dt_s=dt)
    for k, v in kw.items():
        setattr(fx, k, v)
    return fx


def test_box_in_known_pose_lands_at_world_position(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    # At frame 10 (no cloud) the robot is at (10/15, 0) with yaw 0.2 rad; a box 3 m ahead and
    # 1 m left in the base frame is at pose @ (3, 1).
    yaw = 0.3 * 10 / 15
    expected = (10 / 15 + 3 * math.cos(yaw) - 1 * math.sin(yaw), 3 * math.sin(yaw) + math.cos(yaw))
    fx.boxes = {10: [(7, (3.0, 1.0, -0.2, 0.5, 0.5, 1.7, 0.0))]}
    fx.write(tmp_path)
    seq = load_sequence(tmp_path, fx.name)
    boxes = seq.boxes()
    assert boxes.track_id.tolist() == [7]
    np.testing.assert_allclose(boxes.xy_world[0], expected, atol=1e-9)
    assert boxes.t_s[0] == pytest.approx(fx.t0_s + 10 * fx.dt_s)
    assert boxes.bottom_z_base[0] == pytest.approx(-0.2 - 0.85)


def test_frames_timestamps_and_poses(tmp_path: Path) -> None:
    fx = _moving_robot_fixture(frame_id_as_string=True)
    fx.write(tmp_path)
    seq = egonemo.load_sequence(tmp_path / fx.split, fx.name)  # a split root works too
    assert seq.frame_ids.tolist() == [0, 20, 40]
    np.testing.assert_allclose(seq.timestamps_s - fx.t0_s, [0, 20 / 15, 40 / 15], atol=1e-6)
    assert seq.world_T_base.shape == (3, 4, 4)
    np.testing.assert_allclose(seq.world_T_base[1], fx.world_T_base[20], atol=1e-12)
    # A label frame beyond the listed range: its time is extrapolated over frame_id.
    np.testing.assert_allclose(seq.frame_times(np.array([50])) - fx.t0_s, [50 / 15], atol=1e-6)


def test_pose_interpolated_between_frames_with_odometry(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    fx.world_T_base = {
        0: pose_from_xy_yaw(0, 0, 6.0),
        20: pose_from_xy_yaw(2, 4, 0.4),
        40: pose_from_xy_yaw(2, 4, 0.4),
    }
    fx.write(tmp_path)
    seq = load_sequence(tmp_path, fx.name)
    pose = seq.frame_poses(np.array([10]))[0]
    # Half way; yaw along the short arc from 6.0 to 0.4 + 2π.
    mid_yaw = (6.0 + 0.4 + 2 * math.pi) / 2 - 2 * math.pi
    np.testing.assert_allclose(pose, pose_from_xy_yaw(1, 2, mid_yaw), atol=1e-9)


def test_missing_cloud_and_missing_odometry_skip_with_warning(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    root = fx.write(tmp_path)
    (root / "pointclouds" / "lower_velodyne" / fx.name / "000020.pcd").unlink()
    odo_path = root / "odometry" / f"{fx.name}.json"
    odo = json.loads(odo_path.read_text())
    del odo["odometry"]["000040.pcd"]
    odo_path.write_text(json.dumps(odo))
    seq = load_sequence(tmp_path, fx.name)
    assert seq.frame_ids.tolist() == [0]
    text = "\n".join(seq.warnings)
    assert "frame 20" in text and "000020.pcd" in text
    assert "frame 40" in text and "odometry" in text


def test_no_odometry_at_all_is_an_error(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    root = fx.write(tmp_path)
    (root / "odometry" / f"{fx.name}.json").unlink()
    with pytest.raises(DataError, match=r"odometry.*rosbags"):
        load_sequence(tmp_path, fx.name)


def test_unknown_sequence_and_bad_json_named(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    root = fx.write(tmp_path)
    with pytest.raises(DataError, match="nope"):
        load_sequence(tmp_path, "nope")
    labels = root / "labels" / "labels_3d" / f"{fx.name}.json"
    labels.parent.mkdir(parents=True, exist_ok=True)
    labels.write_text('{"labels": {"000001.pcd": [{"label_id": "pedestrian:3", "box": {}}]}}')
    with pytest.raises(DataError, match=r"000001\.pcd.*pedestrian:3"):
        load_sequence(tmp_path, fx.name).boxes()


def test_malformed_odometry_entry_names_file_and_frame(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    root = fx.write(tmp_path)
    odo_path = root / "odometry" / f"{fx.name}.json"
    odo = json.loads(odo_path.read_text())
    del odo["odometry"]["000007.pcd"]["orientation"]["w"]
    odo_path.write_text(json.dumps(odo))
    with pytest.raises(DataError, match=rf"{fx.name}\.json, frame 000007\.pcd"):
        load_sequence(tmp_path, fx.name)
