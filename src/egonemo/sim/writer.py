"""Files of a synthetic dataset, in JRDB's on-disk format, plus the ground-truth sidecar.

Paths and calibration come from :mod:`egonemo.jrdb_format`, which the readers use too. Every
file is written atomically and deterministically (no clocks, fixed key order, fixed zip
dates), so one seed gives byte-identical datasets.

Per split root (``train_dataset_with_activity/`` or ``test_dataset_without_labels/``):

- ``pointclouds/{upper,lower}_velodyne/<seq>/NNNNNN.pcd``: fields ``x y z intensity``
  (float32) in each sensor's own frame, written by pypcd4;
- ``labels/labels_3d/<seq>.json``: every frame, the boxes of the people seen (or bridged
  through a short occlusion) in that frame's base frame (:mod:`egonemo.sim.labels`);
- ``timestamps/<seq>/frames_pc.json``: exactly the frames that have point clouds;
- ``odometry/<seq>.json``: HST-style ``world_T_base`` for every frame;
- ``calibration/defaults.yaml``: JRDB's LiDAR-to-base calibration.

``<out>/ground_truth/<seq>.npz`` keeps the layout, the simulated tracks (true positions, every
person at every frame) and which rows are labelled; read it with :func:`load_ground_truth`.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import yaml
from pypcd4.pypcd4 import Encoding, PointCloud

from egonemo.config import atomic_write_bytes, atomic_write_text
from egonemo.errors import DataError
from egonemo.geometry import FloatArray, quaternion_from_pose
from egonemo.jrdb_format import (
    CALIBRATION_KEYS,
    JRDB_CALIBRATION,
    calibration_path,
    frame_name,
    frames_pc_path,
    labels_3d_path,
    odometry_path,
    pointcloud_path,
)

PCD_FORMATS = {
    "ascii": Encoding.ASCII,
    "binary": Encoding.BINARY,
    "binary_compressed": Encoding.BINARY_COMPRESSED,
}


def _json_bytes(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode()


def pcd_bytes(points: npt.NDArray[np.float32], pcd_format: str) -> bytes:
    """A PCD file with fields ``x y z intensity`` (float32) holding ``points`` (N, 4)."""
    buf = io.BytesIO()
    cloud = PointCloud.from_xyzi_points(np.ascontiguousarray(points, dtype=np.float32))
    cloud.save(buf, encoding=PCD_FORMATS[pcd_format])
    return buf.getvalue()


def write_pointcloud(
    split_root: Path,
    lidar: str,
    sequence: str,
    frame: int,
    points: npt.NDArray[np.float32],
    pcd_format: str,
) -> None:
    atomic_write_bytes(
        pointcloud_path(split_root, lidar, sequence, frame), pcd_bytes(points, pcd_format)
    )


def write_calibration(split_root: Path) -> None:
    """``calibration/defaults.yaml`` with JRDB's calibrated LiDAR offsets."""
    calibrated = {
        CALIBRATION_KEYS[name]: {
            "translation": [float(v) for v in cal.translation_m],
            "rotation": [float(v) for v in cal.rotation_rad],
        }
        for name, cal in JRDB_CALIBRATION.items()
    }
    doc = {"calibrated": calibrated, "frames": {"global": "base_link", "rgb360": "occam"}}
    atomic_write_text(calibration_path(split_root), yaml.safe_dump(doc, sort_keys=False))


def write_labels(split_root: Path, sequence: str, labels: dict[str, list[dict[str, Any]]]) -> None:
    """``labels_3d/<seq>.json``: ``{"labels": {"NNNNNN.pcd": [label, ...]}}``."""
    atomic_write_bytes(labels_3d_path(split_root, sequence), _json_bytes({"labels": labels}))


def write_frames_pc(
    split_root: Path, sequence: str, frames: npt.NDArray[np.int64], timestamps_s: FloatArray
) -> None:
    """``frames_pc.json`` listing the frames that have point clouds, with epoch timestamps."""
    data = []
    for frame, stamp in zip(frames, timestamps_s, strict=True):
        t = round(float(stamp), 6)
        name = frame_name(int(frame))
        data.append(
            {
                "frame_id": int(frame),
                "timestamp": t,
                "pointclouds": [
                    {"name": lidar, "url": f"pointclouds/{lidar}/{sequence}/{name}", "timestamp": t}
                    for lidar in ("upper_velodyne", "lower_velodyne")
                ],
            }
        )
    atomic_write_bytes(frames_pc_path(split_root, sequence), _json_bytes({"data": data}))


def write_odometry(split_root: Path, sequence: str, world_T_base: FloatArray) -> None:
    """HST-style odometry: the base pose in the world frame for every frame (T, 4, 4)."""
    quats = quaternion_from_pose(world_T_base)
    odom = {}
    for i, (pose, q) in enumerate(zip(world_T_base, quats, strict=True)):
        odom[frame_name(i)] = {
            "position": {k: round(float(pose[j, 3]), 6) for j, k in enumerate("xyz")},
            "orientation": {k: round(float(q[j]), 9) for j, k in enumerate("xyzw")},
        }
    atomic_write_bytes(odometry_path(split_root, sequence), _json_bytes({"odometry": odom}))


def write_splits(out_dir: Path, splits: dict[str, Any]) -> None:
    atomic_write_text(out_dir / "splits.yaml", yaml.safe_dump(splits, sort_keys=False))


# --------------------------------------------------------------------------- ground truth


class GroundTruth(NamedTuple):
    """What the simulator knows about one sequence (scene frame: metres, floor at z = 0).

    The world (odometry) frame has the scene's x, y and its origin at base height:
    ``z_world = z_scene − base_height_m``.
    """

    sequence: str
    location: str
    family: str
    variant: str
    boxes: FloatArray
    """(B, 7) cx, cy, hx, hy, yaw, z_min, z_max (half sizes)."""
    box_kinds: npt.NDArray[np.str_]
    cylinders: FloatArray
    """(C, 5) cx, cy, r, z_min, z_max."""
    cylinder_kinds: npt.NDArray[np.str_]
    ceiling_z: float
    """Ceiling height; inf outdoors."""
    region_xy: FloatArray
    """(K, 2) outline of the walkable region."""
    entrances: FloatArray
    """(E, 4) x, y, inward heading, width."""
    entrance_kinds: npt.NDArray[np.str_]
    """(E,) what each entrance looks like (``egonemo.sim.layouts.ENTRANCE_KINDS``)."""
    attractors: FloatArray
    """(A, 3) x, y, facing of the seats, counters, doors and spots to stand."""
    attractor_kinds: npt.NDArray[np.str_]
    grid_origin_xy: FloatArray
    """(2,) centre of walkable-grid cell (0, 0)."""
    grid_resolution_m: float
    walkable: npt.NDArray[np.bool_]
    """(H, W) cells a body centre may occupy (rows along y)."""
    tracks: npt.NDArray[np.void]
    """Structured (M,): frame, t_s, track_id, x, y, vx, vy, facing_rad, height_m, mode.

    ``mode``: 0 walking, 1 waiting at an attractor, 2 standing in a group, 3 seated, 4 a short
    stop on the way.
    """
    robot_xy_yaw: FloatArray
    """(T, 3) robot pose per frame, scene frame."""
    base_height_m: float
    frame_dt_s: float
    lidar_frames: npt.NDArray[np.int64]
    """Frames that have point clouds."""
    split_root: str
    """Name of the split root holding the sequence's JRDB files."""
    labelled: npt.NDArray[np.bool_]
    """(M,) whether each ``tracks`` row has a box in ``labels_3d`` (seen, or in a bridged gap;
    see :mod:`egonemo.sim.labels`). The boxes carry the annotation error; ``tracks`` does not."""
    num_points: npt.NDArray[np.int64]
    """(M,) returns of both LiDARs on each ``tracks`` row's person at that frame (JRDB's rig,
    whichever rig recorded the clouds: people are labelled the same under every rig)."""
    sensor_rig: str = "jrdb"
    """The LiDAR rig that recorded the point clouds (:func:`egonemo.sim.sensors.draw_rig`)."""


TRACK_DTYPE = np.dtype(
    [
        ("frame", np.int32),
        ("t_s", np.float64),
        ("track_id", np.int32),
        ("x", np.float64),
        ("y", np.float64),
        ("vx", np.float64),
        ("vy", np.float64),
        ("facing_rad", np.float64),
        ("height_m", np.float64),
        ("mode", np.int8),
    ]
)


def ground_truth_path(out_dir: Path, sequence: str) -> Path:
    return Path(out_dir) / "ground_truth" / f"{sequence}.npz"


def write_ground_truth(out_dir: Path, gt: GroundTruth) -> None:
    """An ``.npz`` archive, built with fixed zip dates so its bytes depend only on the data."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in gt._asdict().items():
            array = np.asarray(value)
            member = io.BytesIO()
            np.lib.format.write_array(member, array, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, member.getvalue())
    atomic_write_bytes(ground_truth_path(out_dir, gt.sequence), buf.getvalue())


def load_ground_truth(out_dir: str | Path, sequence: str) -> GroundTruth:
    """The ground-truth sidecar of ``sequence`` in the dataset at ``out_dir``."""
    path = ground_truth_path(Path(out_dir), sequence)
    if not path.is_file():
        raise DataError(f"{path}: no ground truth for sequence '{sequence}' (is it simulated?)")
    with np.load(path, allow_pickle=False) as data:
        values: dict[str, Any] = {}
        optional = GroundTruth._field_defaults
        missing = [
            name for name in GroundTruth._fields if name not in data.files and name not in optional
        ]
        if missing:
            raise DataError(
                f"{path}: no {', '.join(missing)}; written by an older egonemo, simulate it again"
            )
        for name in GroundTruth._fields:
            if name not in data.files:
                continue  # a field with a default, from before it existed
            array = data[name]
            if array.ndim == 0 and array.dtype.kind in "UfSb":
                values[name] = array.item()
            else:
                values[name] = array
        return GroundTruth(**values)
