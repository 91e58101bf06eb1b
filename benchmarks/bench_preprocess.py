"""Preprocessing throughput: scan records per second with one worker and with all workers.

Writes a JRDB-format dataset (unless ``--data`` names one): ``--sequences`` sequences of
``--frames`` label frames at 15 Hz with ``--people`` walkers, a pair of clouds (upper and lower,
``--points`` points each, binary_compressed) every 20th frame as the synthetic world writes
them, HST odometry for every frame. Then it times ``egonemo.data.preprocess.preprocess`` from an
empty cache with ``--workers 1`` and with every worker count in ``--parallel``, and a rerun that
finds everything current.

    NUMBA_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_preprocess.py
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from pypcd4.pypcd4 import Encoding, PointCloud

from egonemo.data.preprocess import PreprocessConfig, preprocess
from egonemo.geometry import invert, pose_from_xy_yaw, quaternion_from_pose, transform_points
from egonemo.jrdb_format import JRDB_CALIBRATION, LIDARS

DT_S = 1 / 15
CLOUD_EVERY = 20


def _cloud(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) base-frame points: floor rings out to 25 m, two corridor walls, clutter."""
    k = n // 3
    r = rng.choice(np.linspace(1.5, 25.0, 16), k)
    a = rng.uniform(0, 2 * math.pi, k)
    floor = np.column_stack([r * np.cos(a), r * np.sin(a), np.full(k, -0.74)])
    wx = rng.uniform(-25, 25, k)
    walls = np.column_stack(
        [wx, np.where(rng.random(k) < 0.5, 3.0, -3.0), rng.uniform(-0.74, 2.5, k)]
    )
    rest = n - 2 * k
    clutter = rng.uniform([-15, -3, -0.74], [15, 3, 1.5], (rest, 3))
    xyz = np.vstack([floor, walls, clutter])
    intensity = rng.integers(0, 100, (n, 1)).astype(float)  # integers: LZF has work to do
    return np.hstack([xyz, intensity]).astype(np.float32)


def write_dataset(root: Path, sequences: int, frames: int, people: int, points: int) -> None:
    split = root / "train_dataset_with_activity"
    (split / "calibration").mkdir(parents=True, exist_ok=True)
    calib = {
        "calibrated": {
            "lidar_upper_to_rgb": {"translation": [0, 0, -0.33529], "rotation": [0, 0, 0.085]},
            "lidar_lower_to_rgb": {"translation": [0, 0, 0.13511], "rotation": [0, 0, 0]},
        }
    }
    (split / "calibration" / "defaults.yaml").write_text(json.dumps(calib))
    for s in range(sequences):
        rng = np.random.default_rng(s)
        name = f"bench-{s:02d}"
        poses = pose_from_xy_yaw(
            0.4 * np.arange(frames) * DT_S, 0.0, 0.05 * np.arange(frames) * DT_S
        )
        odo = {}
        for f, (pose, q) in enumerate(zip(poses, quaternion_from_pose(poses), strict=True)):
            odo[f"{f:06d}.pcd"] = {
                "position": dict(zip("xyz", pose[:3, 3].tolist(), strict=True)),
                "orientation": dict(zip("xyzw", q.tolist(), strict=True)),
            }
        (split / "odometry").mkdir(exist_ok=True)
        (split / "odometry" / f"{name}.json").write_text(json.dumps({"odometry": odo}))
        start = rng.uniform([-20, -2.5], [20, 2.5], (people, 2))
        vel = rng.normal(0, 1, (people, 2)) * [1.2, 0.1]
        labels = {}
        for f in range(frames):
            world = start + vel * f * DT_S
            base = transform_points(invert(poses[f]), world)
            labels[f"{f:06d}.pcd"] = [
                {
                    "label_id": f"pedestrian:{p}",
                    "box": {
                        "cx": b[0],
                        "cy": b[1],
                        "cz": -0.2,
                        "l": 0.5,
                        "w": 0.6,
                        "h": 1.7,
                        "rot_z": 0.0,
                    },
                    "attributes": {"num_points": 50, "distance": 5.0},
                    "file_id": f"{f:06d}.pcd",
                }
                for p, b in enumerate(base.tolist())
            ]
        (split / "labels" / "labels_3d").mkdir(parents=True, exist_ok=True)
        (split / "labels" / "labels_3d" / f"{name}.json").write_text(json.dumps({"labels": labels}))
        data = []
        for f in range(0, frames, CLOUD_EVERY):
            stamp = 1.55e9 + f * DT_S
            clouds = [
                {"name": lidar, "url": f"x/{lidar}/{name}/{f:06d}.pcd", "timestamp": stamp}
                for lidar in LIDARS
            ]
            data.append({"frame_id": f, "timestamp": stamp, "pointclouds": clouds})
            base_pts = _cloud(rng, 2 * points)
            for lidar, part in zip(LIDARS, (base_pts[::2], base_pts[1::2]), strict=True):
                raw = part.copy()
                raw[:, :3] = transform_points(
                    invert(JRDB_CALIBRATION[lidar].base_T_lidar()), part[:, :3]
                )
                path = split / "pointclouds" / lidar / name / f"{f:06d}.pcd"
                path.parent.mkdir(parents=True, exist_ok=True)
                PointCloud.from_xyzi_points(raw).save(path, encoding=Encoding.BINARY_COMPRESSED)
        (split / "timestamps" / name).mkdir(parents=True, exist_ok=True)
        (split / "timestamps" / name / "frames_pc.json").write_text(json.dumps({"data": data}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, help="an existing dataset (else one is written)")
    parser.add_argument("--sequences", type=int, default=4)
    parser.add_argument("--frames", type=int, default=900, help="label frames per sequence")
    parser.add_argument("--people", type=int, default=20)
    parser.add_argument("--points", type=int, default=30000, help="points per LiDAR per frame")
    parser.add_argument("--parallel", type=int, nargs="*", default=[os.cpu_count() or 1])
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="egonemo-bench-"))
    try:
        data = args.data
        if data is None:
            data = work / "data"
            t = time.perf_counter()
            write_dataset(data, args.sequences, args.frames, args.people, args.points)
            print(f"wrote the dataset in {time.perf_counter() - t:.1f} s")
        cfg = PreprocessConfig()
        for workers in [1, *args.parallel]:
            cache = work / f"cache-{workers}"
            t = time.perf_counter()
            summary = preprocess(data, cache, cfg, workers=workers, progress=False)
            elapsed = time.perf_counter() - t
            print(
                f"workers {workers}: {summary.num_records} records ({len(summary.processed)} "
                f"sequences, {summary.num_samples} samples in crops) in {elapsed:.2f} s = "
                f"{summary.num_records / elapsed:.2f} records/s"
            )
        t = time.perf_counter()
        again = preprocess(data, work / "cache-1", cfg, workers=1, progress=False)
        print(
            f"rerun, all current: {len(again.skipped)} skipped in {time.perf_counter() - t:.2f} s"
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
