from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import egonemo
from egonemo.data.jrdb import load_sequence, read_frames_pc, read_labels_3d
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


def _labels_file(tmp_path: Path, labels: object) -> Path:
    path = tmp_path / "labels.json"
    path.write_text(json.dumps({"labels": labels}))
    return path


@pytest.mark.parametrize(
    ("labels", "match"),
    [
        ({"000003.pcd": ["pedestrian:1"]}, r"frame 000003\.pcd, label 0: expected an object"),
        ({"000003.pcd": {"label_id": "pedestrian:1"}}, r"frame 000003\.pcd: expected a list"),
        ({"000003.pcd": 5}, r"frame 000003\.pcd: expected a list of labels, got 5"),
        ({"x.pcd": []}, r"frame key 'x\.pcd'"),
    ],
    ids=["label-is-a-string", "frame-is-an-object", "frame-is-a-number", "bad-frame-key"],
)
def test_malformed_labels_entry_names_file_and_frame(
    tmp_path: Path, labels: object, match: str
) -> None:
    path = _labels_file(tmp_path, labels)
    with pytest.raises(DataError, match=rf"labels {path}.*{match}"):
        read_labels_3d(path)


def _box(**fields: float) -> dict[str, object]:
    box = {"cx": 1.0, "cy": 2.0, "cz": -0.2, "l": 0.5, "w": 0.5, "h": 1.7, "rot_z": 0.0}
    return {"label_id": "pedestrian:4", "box": {**box, **fields}}


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"cx": math.nan}, "box field cx is nan"),
        ({"rot_z": math.inf}, "box field rot_z is inf"),
        ({"h": -1.0}, "box field h is -1.0; expected >= 0"),
    ],
    ids=["nan-cx", "inf-rot", "negative-height"],
)
def test_bad_box_field_names_file_frame_label_and_field(
    tmp_path: Path, fields: dict[str, float], match: str
) -> None:
    path = _labels_file(tmp_path, {"000009.pcd": [_box(**fields)]})
    with pytest.raises(
        DataError, match=rf"{path}, frame 000009\.pcd, label 'pedestrian:4'.*{match}"
    ):
        read_labels_3d(path)


def test_far_box_is_left_out_with_a_warning(tmp_path: Path) -> None:
    # cx = 3e5 m made the world-frame frequency raster ~10^13 cells: a MemoryError.
    from egonemo.data.records import RecordConfig, build_scan_records

    from .jrdb_fixture import small_dataset

    fx = small_dataset(tmp_path)
    fx.boxes[5].append((9, (3e5, 0.0, -0.2, 0.5, 0.5, 1.7, 0.0)))
    fx.boxes[6].append((8, (1.0, 1.0, -0.2, 40.0, 0.5, 1.7, 0.0)))  # 40 m long
    fx.write(tmp_path)
    seq = load_sequence(tmp_path, fx.name)
    boxes = seq.boxes()
    assert 9 not in boxes.track_id and 8 not in boxes.track_id
    assert len(boxes.track_id) == 2 * 61
    warning = next(w for w in seq.warnings if "left out" in w)
    assert "left out 2 pedestrian boxes" in warning and "frame 5, pedestrian:9" in warning
    assert len(build_scan_records(seq, RecordConfig()).records) == 4


def test_timestamps_nan_and_duplicates_name_file_and_frame(tmp_path: Path) -> None:
    path = tmp_path / "frames_pc.json"
    entry = {"frame_id": 3, "timestamp": 1.0, "pointclouds": []}
    path.write_text(json.dumps({"data": [{**entry, "timestamp": math.nan}]}))
    with pytest.raises(DataError, match=rf"{path}, frame 3 \(entry 0\): timestamp is nan"):
        read_frames_pc(path)
    path.write_text(json.dumps({"data": [entry, {**entry, "frame_id": "000003"}]}))
    with pytest.raises(DataError, match=r"frame 3 \(entry 1\): frame listed twice"):
        read_frames_pc(path)
    path.write_text(json.dumps({"data": ["000003"]}))
    with pytest.raises(DataError, match=r"entry 0 is '000003' \(string\); expected an object"):
        read_frames_pc(path)


def test_nan_odometry_names_frame_and_field(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    root = fx.write(tmp_path)
    odo_path = root / "odometry" / f"{fx.name}.json"
    odo = json.loads(odo_path.read_text())
    odo["odometry"]["000007.pcd"]["position"]["y"] = math.nan
    odo_path.write_text(json.dumps(odo))
    with pytest.raises(DataError, match=r"frame 000007\.pcd: position\.y is nan"):
        load_sequence(tmp_path, fx.name)


def test_nan_calibration_names_the_field(tmp_path: Path) -> None:
    fx = _moving_robot_fixture()
    root = fx.write(tmp_path)
    calib = root / "calibration" / "defaults.yaml"
    calib.write_text(DEFAULTS_YAML.replace("[0, 0, 0.085]", "[0, .nan, 0.085]"))
    with pytest.raises(DataError, match=r"calibrated\.lidar_upper_to_rgb\.rotation is \[0, nan"):
        load_sequence(tmp_path, fx.name)


@pytest.mark.parametrize(
    "points",
    [np.zeros((0, 4), np.float32), np.full((4, 4), np.nan, np.float32)],
    ids=["empty", "all-nan"],
)
def test_empty_clouds_fail_the_sequence_not_make_records(
    tmp_path: Path, points: np.ndarray
) -> None:
    from egonemo.data.records import RecordConfig, build_scan_records

    fx = _moving_robot_fixture()
    root = fx.write(tmp_path)
    for f in fx.frame_ids:
        write_pcd(root / "pointclouds" / "lower_velodyne" / fx.name / f"{f:06d}.pcd", points)
    seq = load_sequence(tmp_path, fx.name)
    with pytest.raises(DataError, match=r"frame 20: point cloud .*000020\.pcd holds no"):
        seq.read_scan(1)
    with pytest.raises(DataError, match=rf"{fx.name}: none of its 3 scans .* is readable"):
        build_scan_records(seq, RecordConfig())
