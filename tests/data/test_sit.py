"""A hand-made SiT scene in the real layout: numeric frame names, global labels, 4x4 poses."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import egonemo
from egonemo.data.cache import read_manifest
from egonemo.data.preprocess import PreprocessConfig, preprocess
from egonemo.errors import DataError
from egonemo.geometry import pose_from_xy_yaw

from .jrdb_fixture import write_pcd

FRAMES = 12  # 0..11, so that "10" must sort after "9"


def _lidar_pose(i: int) -> np.ndarray:
    # The LiDAR 0.8 m above the global origin plane, driving +y and turned by 0.3 rad.
    return pose_from_xy_yaw(1.0, 0.2 * i, 0.3, 0.8)


def _write_scene(root: Path, interval_s: float = 0.2) -> Path:
    scene = root / "Cafeteria" / "Cafeteria_1"
    for i in range(FRAMES):
        pts = np.array([[4.0, 0.0, -0.8, 5.0]] * 10 + [[0.0, 3.0, 0.5, 9.0]] * 10)
        write_pcd(scene / "velo" / "concat" / "data" / f"{i}.pcd", pts)
        (scene / "ego_trajectory").mkdir(parents=True, exist_ok=True)
        (scene / "ego_trajectory" / f"{i}.txt").write_text(
            ",".join(f"{v:.10f}" for v in _lidar_pose(i).ravel())
        )
        walker = (5.0 + 1.25 * i * interval_s, 3.0)  # global, walking +x at 1.25 m/s
        lines = [
            f"Pedestrian Pedestrian:4 1.7 0.5 0.6 {walker[0]} {walker[1]} 0.85 0.0",
            "Pedestrain_sitting Pedestrain_sitting:9 1.2 0.5 0.5 -2.0 1.0 0.6 1.0",
            "Car Car:1 1.5 4.0 1.8 10.0 10.0 0.75 0.0",
        ]
        (scene / "label_3d").mkdir(parents=True, exist_ok=True)
        (scene / "label_3d" / f"{i}.txt").write_text("\n".join(lines) + "\n")
    return scene


def test_sit_scene_frames_poses_and_motion(tmp_path: Path) -> None:
    _write_scene(tmp_path)
    seq = egonemo.load_sit_sequence(tmp_path, "Cafeteria_1")
    assert seq.frame_ids.tolist() == list(range(FRAMES))
    np.testing.assert_allclose(seq.timestamps_s, 0.2 * np.arange(FRAMES))
    np.testing.assert_allclose(seq.world_T_base[10], _lidar_pose(10), atol=1e-9)
    assert seq.scan(0).shape == (20, 4)
    boxes = seq.boxes()
    assert sorted(set(boxes.track_id.tolist())) == [4, 9]  # the car is not a pedestrian
    # Box bottom 0 in global is -0.8 in the LiDAR frame (0.85 - 1.7/2 = 0).
    assert boxes.bottom_z_base[boxes.track_id == 4][0] == pytest.approx(-0.8)
    samples = seq.motion_samples()
    walk, sit = samples[samples["track_id"] == 4], samples[samples["track_id"] == 9]
    np.testing.assert_allclose(walk["speed_mps"], 1.25, atol=1e-6)
    np.testing.assert_allclose(walk["heading_rad"], 0.0, atol=1e-6)
    np.testing.assert_allclose(sit["speed_mps"], 0.0, atol=1e-9)


def test_sit_frame_interval_is_configurable(tmp_path: Path) -> None:
    _write_scene(tmp_path, interval_s=0.1)
    seq = egonemo.load_sit_sequence(tmp_path, "Cafeteria_1", frame_interval_s=0.1)
    walk = seq.motion_samples()
    np.testing.assert_allclose(walk["speed_mps"][walk["track_id"] == 4], 1.25, atol=1e-6)


def test_sit_missing_label_and_pose_warn(tmp_path: Path) -> None:
    scene = _write_scene(tmp_path)
    (scene / "label_3d" / "3.txt").unlink()
    (scene / "ego_trajectory" / "5.txt").write_text("1,2,3")
    seq = egonemo.load_sit_sequence(tmp_path, "Cafeteria_1")
    assert 5 not in seq.frame_ids.tolist() and 3 in seq.frame_ids.tolist()
    text = "\n".join(seq.warnings)
    assert "frame 3" in text and "3.txt" in text
    assert "frame 5" in text and "16 numbers" in text
    with pytest.raises(DataError, match="Lobby_2"):
        egonemo.load_sit_sequence(tmp_path, "Lobby_2")


def test_sit_preprocess(tmp_path: Path) -> None:
    _write_scene(tmp_path)
    cfg = PreprocessConfig()
    summary = preprocess(tmp_path, tmp_path / "cache", cfg, progress=False)
    assert summary.processed == ["sit/Cafeteria_1"]
    assert summary.num_records == 1  # frame 0 (scan_every 20)
    entry = read_manifest(tmp_path / "cache")["sit/Cafeteria_1"]
    assert entry.dataset == "sit" and entry.split == "train"
    assert math.isfinite(entry.num_samples)
