"""Robot odometry from a sequence's ROS1 bag (nav_msgs/Odometry), written here with rosbags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

from egonemo.data.jrdb import load_sequence
from egonemo.errors import DataError
from egonemo.geometry import pose_from_xy_yaw, yaw_from_pose

from .jrdb_fixture import JrdbFixture

T0 = 1_550_000_000.0


def _write_bag(path: Path, topic: str, times_s: np.ndarray) -> None:
    """Odometry at ``times_s``: the robot at x = t - T0 (1 m/s), yaw = 0.1 (t - T0)."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    path.parent.mkdir(parents=True, exist_ok=True)
    with Writer(path) as writer:
        conn = writer.add_connection(topic, "nav_msgs/msg/Odometry", typestore=ts)
        for n, when in enumerate(times_s):
            rel = when - T0
            sec = int(when)
            nanosec = round((when - sec) * 1e9)
            yaw = 0.1 * rel
            msg = t["nav_msgs/msg/Odometry"](
                header=t["std_msgs/msg/Header"](
                    seq=n,
                    stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                    frame_id="odom",
                ),
                child_frame_id="base_link",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](
                    pose=t["geometry_msgs/msg/Pose"](
                        position=t["geometry_msgs/msg/Point"](x=rel, y=0.0, z=0.0),
                        orientation=t["geometry_msgs/msg/Quaternion"](
                            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
                        ),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](
                    twist=t["geometry_msgs/msg/Twist"](
                        linear=t["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0),
                        angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.1),
                    ),
                    covariance=np.zeros(36),
                ),
            )
            writer.write(conn, int(when * 1e9), ts.serialize_ros1(msg, "nav_msgs/msg/Odometry"))


@pytest.mark.parametrize("topic", ["/segway/feedback/wheel_odometry", "/other/odom"])
def test_rosbag_odometry_nearest_message(tmp_path: Path, topic: str) -> None:
    fx = JrdbFixture(frame_ids=[0, 15, 30], t0_s=T0, dt_s=1 / 15)
    root = fx.write(tmp_path)
    (root / "odometry" / f"{fx.name}.json").unlink()
    # Messages at 100 Hz, offset by 3 ms from the frame times: nearest is 3 ms early.
    _write_bag(root / "rosbags" / f"{fx.name}.bag", topic, T0 + 0.003 + np.arange(250) * 0.01)
    kwargs = {} if topic.startswith("/segway") else {"odometry_topic": topic}
    seq = load_sequence(tmp_path, fx.name, **kwargs)  # type: ignore[arg-type]
    assert seq.odometry_file.suffix == ".bag"
    assert seq.frame_ids.tolist() == [0, 15, 30]
    # Frame 15 is at T0 + 1.0; the nearest message is at T0 + 1.003 (x 1.003, yaw 0.1003).
    np.testing.assert_allclose(seq.world_T_base[1], pose_from_xy_yaw(1.003, 0, 0.1003), atol=1e-6)
    assert yaw_from_pose(seq.world_T_base[2]) == pytest.approx(0.2003, abs=1e-6)


def test_rosbag_wrong_topic_is_named(tmp_path: Path) -> None:
    fx = JrdbFixture(frame_ids=[0], t0_s=T0)
    root = fx.write(tmp_path)
    (root / "odometry" / f"{fx.name}.json").unlink()
    _write_bag(root / "rosbags" / f"{fx.name}.bag", "/odom", T0 + np.arange(3) * 0.01)
    with pytest.raises(DataError, match=r"no topic .*wheel_odometry.*/odom"):
        load_sequence(tmp_path, fx.name)
