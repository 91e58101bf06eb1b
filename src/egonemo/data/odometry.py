"""Robot odometry: the pose ``world_T_base`` of the base frame at each point-cloud frame.

Two sources, both planar in practice: the HST-style JSON (``{"odometry": {"000000.pcd":
{"position": {x, y, z}, "orientation": {x, y, z, w}}}}``, as HST's
``extract_robot_odometry_from_rosbag.py`` writes it) and the sequence's ROS1 bag, read through
``rosbags`` with the message nearest to each point-cloud timestamp (HST's rule). Poses at frames
without odometry are interpolated in SE(2) between the nearest frames that have it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from egonemo.errors import DataError
from egonemo.geometry import (
    angle_difference,
    pose_from_translation_quaternion,
    pose_from_xy_yaw,
    yaw_from_pose,
)
from egonemo.jrdb_format import frame_index, json_number

DEFAULT_ODOMETRY_TOPIC = "segway/feedback/wheel_odometry"


MAX_POSITION_M = 1e6
"""Odometry positions beyond this many metres from the origin are rejected as corrupt."""


def read_hst_odometry(path: Path) -> dict[int, np.ndarray]:
    """Poses ``(4, 4)`` keyed by frame index from an HST-style odometry JSON.

    Raises :class:`DataError` naming the file, frame and field for a malformed entry, a value
    that is not a finite number, a position beyond :data:`MAX_POSITION_M` or a zero quaternion.
    """
    try:
        raw = json.loads(Path(path).read_bytes())
    except OSError as err:
        raise DataError(f"cannot read odometry {path}: {err.strerror}") from err
    except (ValueError, RecursionError) as err:  # JSONDecodeError, UnicodeDecodeError, depth
        problem = " ".join(str(err).split())[:200] or type(err).__name__
        raise DataError(f"odometry {path} is not valid JSON: {problem}") from err
    table = raw.get("odometry") if isinstance(raw, Mapping) else None
    if not isinstance(table, Mapping):
        raise DataError(f'odometry {path}: expected a top-level "odometry" mapping of frames')
    frames: list[int] = []
    translations: list[list[float]] = []
    quaternions: list[list[float]] = []
    for key, entry in table.items():
        frame = frame_index(key)
        if frame is None:
            raise DataError(f"{path}: frame key {key!r} is not of the form NNNNNN.pcd")
        where = f"odometry {path}, frame {key}"
        expected = "expected position {x, y, z} and orientation {x, y, z, w} of finite numbers"
        pos = entry.get("position") if isinstance(entry, Mapping) else None
        ori = entry.get("orientation") if isinstance(entry, Mapping) else None
        if not isinstance(pos, Mapping) or not isinstance(ori, Mapping):
            raise DataError(f"{where}: {expected}")
        values: dict[str, float] = {}
        for name, part, keys in (("position", pos, "xyz"), ("orientation", ori, "xyzw")):
            for k in keys:
                if name == "position" and k == "z" and k not in part:
                    number: float | None = 0.0
                else:
                    number = json_number(part.get(k))
                if number is None:
                    raise DataError(f"{where}: {name}.{k} is {part.get(k)!r}; {expected}")
                values[f"{name}.{k}"] = number
        t = [values["position.x"], values["position.y"], values["position.z"]]
        if max(abs(v) for v in t) > MAX_POSITION_M:
            raise DataError(
                f"{where}: position {t} is farther than {MAX_POSITION_M:g} m from the origin"
            )
        q = [values[f"orientation.{k}"] for k in "xyzw"]
        scale = max(abs(v) for v in q)
        if scale < 1e-9:
            raise DataError(f"{where}: zero-norm orientation {q}; expected a unit quaternion")
        frames.append(frame)
        translations.append(t)
        quaternions.append([v / scale for v in q])  # scaled first: no overflow in the norm
    if not frames:
        return {}
    poses = pose_from_translation_quaternion(np.asarray(translations), np.asarray(quaternions))
    return dict(zip(frames, poses, strict=True))


def read_rosbag_odometry(
    path: Path,
    frame_times_s: Mapping[int, float],
    topic: str = DEFAULT_ODOMETRY_TOPIC,
    max_offset_s: float = 0.1,
) -> dict[int, np.ndarray]:
    """Poses keyed by frame index from nav_msgs/Odometry messages of a ROS1 bag.

    Each frame takes the message whose header stamp (the bag time when the stamp is zero) is
    nearest to its timestamp; frames with no message within ``max_offset_s`` get no pose.
    """
    from rosbags.highlevel import AnyReader

    wanted = topic.strip("/")
    times: list[float] = []
    poses: list[np.ndarray] = []
    try:
        with AnyReader([Path(path)]) as reader:
            conns = [c for c in reader.connections if c.topic.strip("/") == wanted]
            if not conns:
                topics = ", ".join(sorted({c.topic for c in reader.connections}))
                raise DataError(f"rosbag {path} has no topic {topic!r} (topics: {topics})")
            for conn, bag_time_ns, raw in reader.messages(connections=conns):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                stamp = msg.header.stamp
                stamp_s = stamp.sec + 1e-9 * stamp.nanosec
                times.append(stamp_s if stamp_s > 0 else 1e-9 * bag_time_ns)
                p, o = msg.pose.pose.position, msg.pose.pose.orientation
                poses.append(
                    pose_from_translation_quaternion([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
                )
    except DataError:
        raise
    except Exception as err:  # rosbags raises ReaderError and others for a damaged bag
        raise DataError(f"cannot read rosbag {path}: {err}") from err
    if not times:
        return {}
    finite = np.isfinite(times) & np.isfinite(np.stack(poses)).all(axis=(1, 2))
    if not finite.all():
        raise DataError(
            f"rosbag {path}, topic {topic!r}: {int((~finite).sum())} odometry messages hold NaN "
            "or infinite values"
        )
    order = np.argsort(times)
    t = np.asarray(times)[order]
    stack = np.stack(poses)[order]
    result: dict[int, np.ndarray] = {}
    for frame, when in frame_times_s.items():
        i = int(np.searchsorted(t, when))
        candidates = [j for j in (i - 1, i) if 0 <= j < len(t)]
        best = min(candidates, key=lambda j: abs(t[j] - when))
        if abs(t[best] - when) <= max_offset_s:
            result[frame] = stack[best]
    return result


def interpolate_poses(
    known_times_s: np.ndarray, known_world_T_base: np.ndarray, query_times_s: np.ndarray
) -> np.ndarray:
    """SE(2) poses ``(Q, 4, 4)`` at ``query_times_s`` from poses ``(K, 4, 4)`` at known times.

    x, y and z are interpolated linearly and yaw along the shorter arc; outside the known range
    the nearest known pose is held. Roll and pitch are dropped (JRDB odometry is planar).
    """
    if len(known_times_s) == 0:
        raise ValueError("interpolate_poses needs at least one known pose")
    order = np.argsort(known_times_s)
    t = np.asarray(known_times_s, dtype=float)[order]
    poses = np.asarray(known_world_T_base, dtype=float)[order]
    q = np.clip(np.asarray(query_times_s, dtype=float), t[0], t[-1])
    hi = np.clip(np.searchsorted(t, q, side="right"), 1, len(t) - 1) if len(t) > 1 else None
    if hi is None:
        return np.broadcast_to(poses[0], (len(q), 4, 4)).copy()
    lo = hi - 1
    span = t[hi] - t[lo]
    frac = np.where(span > 0, (q - t[lo]) / np.where(span > 0, span, 1.0), 0.0)
    xyz = poses[lo, :3, 3] + frac[:, None] * (poses[hi, :3, 3] - poses[lo, :3, 3])
    yaw_lo, yaw_hi = yaw_from_pose(poses[lo]), yaw_from_pose(poses[hi])
    yaw = yaw_lo + frac * angle_difference(yaw_hi, yaw_lo)
    return pose_from_xy_yaw(xyz[:, 0], xyz[:, 1], yaw, xyz[:, 2])
