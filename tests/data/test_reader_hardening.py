"""Corrupt or absurd inputs past the readers: the frequency raster, SiT labels and poses."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import egonemo
from egonemo.data.frequency import (
    MAX_BOX_EXTENT_M,
    MAX_BOX_RANGE_M,
    footprint_histogram,
    implausible_boxes,
)
from egonemo.data.sequence import Boxes
from egonemo.errors import DataError
from egonemo.geometry import pose_from_xy_yaw

from .jrdb_fixture import write_pcd


def _boxes(xy: list[tuple[float, float]], size_m: float = 0.5) -> Boxes:
    n = len(xy)
    return Boxes(
        t_s=np.zeros(n),
        frame_id=np.zeros(n, np.int64),
        track_id=np.arange(n),
        xy_world=np.asarray(xy, dtype=float),
        yaw_world=np.zeros(n),
        length_m=np.full(n, size_m),
        width_m=np.full(n, size_m),
        bottom_z_base=np.zeros(n),
    )


@pytest.mark.parametrize(
    ("boxes", "match"),
    [
        (_boxes([(0.0, 0.0), (3e5, 3e5)]), "span 3e\\+05 m x 3e\\+05 m"),
        (_boxes([(0.0, 0.0)], size_m=500.0), "a box 707 m across"),
        (_boxes([(0.0, math.nan)]), "xy_world holds NaN"),
    ],
    ids=["far-apart", "huge-box", "nan-position"],
)
def test_absurd_raster_is_a_data_error_not_a_memory_error(boxes: Boxes, match: str) -> None:
    with pytest.raises(DataError, match=match):
        footprint_histogram(boxes)


def test_implausible_boxes_by_hand() -> None:
    xy = np.array([[3.0, 4.0], [MAX_BOX_RANGE_M, 0.0], [MAX_BOX_RANGE_M, 1.0], [0.0, math.nan]])
    sizes = np.array([0.5, MAX_BOX_EXTENT_M, 0.5, 0.5])
    assert implausible_boxes(xy, sizes, np.full(4, 0.5)).tolist() == [False, False, True, True]
    assert implausible_boxes(xy[:1], [MAX_BOX_EXTENT_M + 0.1], [0.5]).tolist() == [True]


def _sit_scene(root: Path, label_line: str) -> None:
    scene = root / "Cafeteria" / "Cafeteria_1"
    for i in range(3):
        write_pcd(scene / "velo" / "concat" / "data" / f"{i}.pcd", np.ones((4, 4)))
        (scene / "ego_trajectory").mkdir(parents=True, exist_ok=True)
        pose = pose_from_xy_yaw(10.0 * i, 0.0, 0.0)
        (scene / "ego_trajectory" / f"{i}.txt").write_text(",".join(map(str, pose.ravel())))
        (scene / "label_3d").mkdir(parents=True, exist_ok=True)
        walker = f"Pedestrian Pedestrian:4 1.7 0.5 0.6 {10.0 * i + 2} 1.0 0.85 0.0"
        (scene / "label_3d" / f"{i}.txt").write_text(walker + "\n" + label_line + "\n")


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ("Pedestrian Pedestrian:5 1.7 0.5 0.6 nan 1.0 0.85 0.0", "field x is nan"),
        ("Pedestrian Pedestrian:5 -1.7 0.5 0.6 1.0 1.0 0.85 0.0", "field h is -1.7"),
    ],
    ids=["nan-x", "negative-height"],
)
def test_sit_bad_label_names_file_line_and_field(tmp_path: Path, line: str, match: str) -> None:
    _sit_scene(tmp_path, line)
    seq = egonemo.load_sit_sequence(tmp_path, "Cafeteria_1")
    with pytest.raises(DataError, match=rf"label_3d/0\.txt line 2: {match}"):
        seq.boxes()


def test_sit_far_box_left_out_and_nan_pose_skipped(tmp_path: Path) -> None:
    _sit_scene(tmp_path, "Pedestrian Pedestrian:5 1.7 0.5 0.6 3e5 1.0 0.85 0.0")
    bad_pose = tmp_path / "Cafeteria" / "Cafeteria_1" / "ego_trajectory" / "2.txt"
    bad_pose.write_text(",".join(["nan"] + ["0"] * 15))
    seq = egonemo.load_sit_sequence(tmp_path, "Cafeteria_1")
    assert seq.frame_ids.tolist() == [0, 1]
    assert any("2.txt" in w and "NaN" in w for w in seq.warnings)
    boxes = seq.boxes()
    assert 5 not in boxes.track_id and (boxes.track_id == 4).sum() == 3
    assert any("left out 3 pedestrian boxes" in w for w in seq.warnings)


def test_sit_empty_cloud_names_frame_and_file(tmp_path: Path) -> None:
    _sit_scene(tmp_path, "")
    write_pcd(tmp_path / "Cafeteria" / "Cafeteria_1" / "velo" / "concat" / "data" / "1.pcd",
              np.zeros((0, 4)))  # fmt: skip
    seq = egonemo.load_sit_sequence(tmp_path, "Cafeteria_1")
    with pytest.raises(DataError, match=r"frame 1: point cloud .*1\.pcd holds no points"):
        seq.read_scan(1)


def test_track_rows_with_nan_are_named_not_a_raw_numpy_error() -> None:
    # Evaluation windows are cut from track rows read from CSVs or labels.
    from egonemo.predict.tracks import make_windows

    t = np.array([0.0, 0.1, math.nan])
    with pytest.raises(ValueError, match=r"row 2 \(track 7\) has t_s=nan"):
        make_windows(t, np.full(3, 7), np.zeros(3), np.zeros(3))
