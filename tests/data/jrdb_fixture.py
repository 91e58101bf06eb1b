"""Hand-made JRDB-format sequences written into a temporary folder, exactly in the real layout.

The clouds and boxes are given in the base frame; the writer stores each LiDAR's points in its
own frame (inverting the released calibration), so a reader that merges them correctly gets
the given base-frame points back.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pypcd4 import Encoding, PointCloud

from egonemo.geometry import invert, pose_from_xy_yaw, quaternion_from_pose, transform_points
from egonemo.jrdb_format import JRDB_CALIBRATION

DEFAULTS_YAML = """\
calibrated:
  # from the JRDB toolkit's calibration/defaults.yaml
  lidar_upper_to_rgb:
    translation: [0, 0, -0.33529]
    rotation: [0, 0, 0.085]
  lidar_lower_to_rgb:
    translation: [0, 0, 0.13511]
    rotation: [0, 0, 0]
frames:
  global: base_link
  rgb360: occam
image:
  width: 3760
  height: 480
  stitched_image_offset: 1880
"""


def write_pcd(path: Path, points: np.ndarray, encoding: str = "binary_compressed") -> None:
    """Write ``(N, 4)`` x, y, z, intensity as a PCD file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    cloud = PointCloud.from_xyzi_points(np.asarray(points, dtype=np.float32))
    cloud.save(path, encoding=Encoding(encoding))


@dataclass
class JrdbFixture:
    """A sequence to write: frames, their poses and clouds, and boxes at label frames."""

    name: str = "test-seq-2019-01-01_0"
    split: str = "train_dataset_with_activity"
    frame_ids: list[int] = field(default_factory=lambda: [0, 1, 2])
    """Frames listed in frames_pc.json (with clouds)."""
    t0_s: float = 1_550_000_000.0
    dt_s: float = 1 / 15
    world_T_base: dict[int, np.ndarray] = field(default_factory=dict)
    """Odometry per frame (written to the HST JSON); may cover more frames than listed."""
    points_base: dict[int, np.ndarray] = field(default_factory=dict)
    """Per listed frame, (N, 4) base-frame points split evenly over the two LiDARs."""
    boxes: dict[int, list[tuple[int, tuple[float, ...]]]] = field(default_factory=dict)
    """Per label frame: (track id, (cx, cy, cz, l, w, h, rot_z)) in the base frame."""
    encoding: str = "binary_compressed"
    frame_id_as_string: bool = False

    def write(self, dataset: Path) -> Path:
        root = dataset / self.split
        (root / "calibration").mkdir(parents=True, exist_ok=True)
        (root / "calibration" / "defaults.yaml").write_text(DEFAULTS_YAML)
        data = []
        for f in self.frame_ids:
            stamp = self.t0_s + f * self.dt_s
            clouds = []
            for lidar in ("upper_velodyne", "lower_velodyne"):
                url = f"/data/jrdb/pointclouds/{lidar}/{self.name}/{f:06d}.pcd"
                clouds.append({"name": lidar, "url": url, "timestamp": stamp + 0.001})
            fid: int | str = f"{f:06d}" if self.frame_id_as_string else f
            data.append({"frame_id": fid, "timestamp": stamp, "pointclouds": clouds})
            pts = self.points_base.get(f, np.array([[5.0, 0.0, 0.0, 1.0]] * 2))
            halves = {"upper_velodyne": pts[::2], "lower_velodyne": pts[1::2]}
            for lidar, part in halves.items():
                lidar_T_base = invert(JRDB_CALIBRATION[lidar].base_T_lidar())
                raw = part.copy()
                raw[:, :3] = transform_points(lidar_T_base, part[:, :3])
                write_pcd(
                    root / "pointclouds" / lidar / self.name / f"{f:06d}.pcd", raw, self.encoding
                )
        ts = root / "timestamps" / self.name
        ts.mkdir(parents=True, exist_ok=True)
        (ts / "frames_pc.json").write_text(json.dumps({"data": data}))
        odo = {}
        for f, pose in self.world_T_base.items():
            q = quaternion_from_pose(pose)
            odo[f"{f:06d}.pcd"] = {
                "position": dict(zip("xyz", map(float, pose[:3, 3]), strict=True)),
                "orientation": dict(zip("xyzw", map(float, q), strict=True)),
            }
        (root / "odometry").mkdir(exist_ok=True)
        (root / "odometry" / f"{self.name}.json").write_text(json.dumps({"odometry": odo}))
        if self.boxes:
            labels = {}
            for f, items in self.boxes.items():
                labels[f"{f:06d}.pcd"] = [
                    {
                        "label_id": f"pedestrian:{track}",
                        "box": dict(
                            zip(("cx", "cy", "cz", "l", "w", "h", "rot_z"), box, strict=True)
                        ),
                        "attributes": {"distance": 1.0, "num_points": 10, "interpolated": True},
                        "observation_angle": 0.0,
                        "file_id": f"{f:06d}.pcd",
                    }
                    for track, box in items
                ]
            (root / "labels" / "labels_3d").mkdir(parents=True, exist_ok=True)
            (root / "labels" / "labels_3d" / f"{self.name}.json").write_text(
                json.dumps({"labels": labels})
            )
        return root


DT = 1 / 15


def floor_and_wall(rng: np.random.Generator) -> np.ndarray:
    floor = np.column_stack([rng.uniform(-12, 12, (600, 2)), np.full(600, -0.74), np.ones(600)])
    wall = np.column_stack(
        [np.full(200, 8.0), rng.uniform(-6, 6, 200), rng.uniform(-0.7, 1.5, 200), np.ones(200)]
    )
    return np.vstack([floor, wall])


def small_dataset(tmp_path: Path, name: str = "seq-a", split: str = "train_dataset") -> JrdbFixture:
    """Robot driving +x facing +y past a walker (track 1) and a far static person (track 2)."""
    rng = np.random.default_rng(0)
    frames = 61
    poses = {f: pose_from_xy_yaw(0.5 * f * DT, 0.0, math.pi / 2) for f in range(frames)}
    boxes = {}
    for f in range(frames):
        walker = np.array([3.0 + 1.0 * f * DT, 2.0, 0.0])  # world, walks +x at 1 m/s
        items = []
        for track, xyz in ((1, walker), (2, np.array([-30.0, 0.0, 0.0]))):  # 2: far away
            b = transform_points(invert(poses[f]), xyz[None])[0]
            items.append((track, (b[0], b[1], -0.2, 0.5, 0.5, 1.1, 0.0)))
        boxes[f] = items
    fx = JrdbFixture(
        name=name,
        split=split,
        frame_ids=[0, 20, 40, 60],
        world_T_base=poses,
        dt_s=DT,
        boxes=boxes,
        points_base={f: floor_and_wall(rng) for f in (0, 20, 40, 60)},
    )
    fx.write(tmp_path)
    return fx
