"""Poses, quaternions, angles and rotations about the sensor, against hand-worked values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egonemo import geometry as g


def random_poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = rng.normal(scale=5.0, size=(n, 3))
    return poses


def test_compose_and_invert_round_trip() -> None:
    a_T_b, b_T_c = random_poses(8, 0), random_poses(8, 1)
    a_T_c = g.compose(a_T_b, b_T_c)
    np.testing.assert_allclose(g.compose(g.invert(a_T_b), a_T_c), b_T_c, atol=1e-12)
    np.testing.assert_allclose(
        g.compose(a_T_b, g.invert(a_T_b)), np.tile(np.eye(4), (8, 1, 1)), atol=1e-12
    )
    np.testing.assert_allclose(g.invert(a_T_b), np.linalg.inv(a_T_b), atol=1e-12)
    pts = np.random.default_rng(2).normal(size=(8, 5, 3))
    back = g.transform_points(g.invert(a_T_b), g.transform_points(a_T_b, pts))
    np.testing.assert_allclose(back, pts, atol=1e-12)


def test_known_planar_pose_by_hand() -> None:
    # Base 2 m ahead and 1 m left in the world, turned 90° left.
    world_T_base = g.pose_from_xy_yaw(2.0, 1.0, math.pi / 2)
    # A point 1 m ahead of the base is 1 m further along world +y.
    np.testing.assert_allclose(
        g.transform_points(world_T_base, [[1.0, 0.0, 0.5]]), [[2.0, 2.0, 0.5]], atol=1e-12
    )
    np.testing.assert_allclose(
        g.transform_points(world_T_base, [[0.0, 1.0]]), [[1.0, 1.0]], atol=1e-12
    )
    np.testing.assert_allclose(
        g.transform_vectors(world_T_base, [[1.0, 0.0]]), [[0.0, 1.0]], atol=1e-12
    )
    assert g.transform_headings(world_T_base, [0.0, 3 * math.pi / 2]) == pytest.approx(
        [math.pi / 2, 0.0]
    )
    assert g.yaw_from_pose(world_T_base) == pytest.approx(math.pi / 2)


def test_yaw_quaternion_round_trip_and_known_values() -> None:
    yaw = np.array([0.0, 0.3, math.pi, 5.9])
    q = g.quaternion_from_yaw(yaw)
    np.testing.assert_allclose(q[1], [0, 0, math.sin(0.15), math.cos(0.15)])
    np.testing.assert_allclose(g.yaw_from_quaternion(q), yaw, atol=1e-12)
    # Not normalised, and scipy's convention agrees.
    assert g.yaw_from_quaternion(2.0 * q[1]) == pytest.approx(0.3)
    pose = g.pose_from_translation_quaternion([1.0, 2.0, 0.0], q[1])
    np.testing.assert_allclose(pose, g.pose_from_xy_yaw(1.0, 2.0, 0.3), atol=1e-12)
    np.testing.assert_allclose(g.quaternion_from_pose(pose), q[1], atol=1e-12)
    # A tilted rotation: yaw of the projected +x axis (ZYX Euler z).
    tilted = Rotation.from_euler("ZYX", [0.7, 0.2, -0.1]).as_quat()
    assert g.yaw_from_quaternion(tilted) == pytest.approx(0.7)
    with pytest.raises(ValueError, match="4 components"):
        g.yaw_from_quaternion([0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="zero norm"):
        g.pose_from_translation_quaternion([0, 0, 0], [0, 0, 0, 0])


@pytest.mark.parametrize(
    ("angle", "wrapped", "to_pi"),
    [
        (0.0, 0.0, 0.0),
        (-0.1, 2 * math.pi - 0.1, -0.1),
        (7.0, 7.0 - 2 * math.pi, 7.0 - 2 * math.pi),
        (math.pi, math.pi, -math.pi),
        (-1e-18, 0.0, -1e-18),
    ],
)
def test_wrapping(angle: float, wrapped: float, to_pi: float) -> None:
    assert float(g.wrap_angle(angle)) == pytest.approx(wrapped, abs=1e-12)
    assert 0.0 <= float(g.wrap_angle(angle)) < 2 * math.pi
    assert float(g.wrap_to_pi(angle)) == pytest.approx(to_pi, abs=1e-12)


def test_circular_mean() -> None:
    assert float(g.circular_mean(np.radians([350.0, 10.0]))) == pytest.approx(0.0, abs=1e-12)
    assert float(g.circular_mean(np.radians([350.0, 20.0]))) == pytest.approx(math.radians(5.0))
    # Weights 3:1 between 0 and 90°: atan2(1, 3).
    assert float(g.circular_mean([0.0, math.pi / 2], weights=[3.0, 1.0])) == pytest.approx(
        math.atan2(1, 3)
    )
    np.testing.assert_allclose(
        g.circular_mean(np.array([[0.1, 0.3], [3.0, 3.2]]), axis=1), [0.2, 3.1], atol=1e-3
    )
    assert g.angle_difference(0.1, 6.2) == pytest.approx(0.1 + 2 * math.pi - 6.2)


def test_rotate_about_sensor_keeps_motion_relative_to_geometry() -> None:
    points = np.array([[1.0, 0.0, 0.4, 7.0], [0.0, 2.0, 1.0, 3.0]])  # x, y, z, intensity
    velocities = np.array([[1.0, 0.0], [0.0, -1.0]])
    headings = np.array([0.0, 3 * math.pi / 2])
    p, v, h = g.rotate_about_sensor(math.pi / 2, points, velocities, headings)
    assert p is not None and v is not None and h is not None
    np.testing.assert_allclose(p, [[0.0, 1.0, 0.4, 7.0], [-2.0, 0.0, 1.0, 3.0]], atol=1e-12)
    np.testing.assert_allclose(v, [[0.0, 1.0], [1.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(h, [math.pi / 2, 0.0], atol=1e-12)
    # The rotated heading is the heading of the rotated velocity, for any angle.
    for angle in (0.3, -2.0, 4.0):
        _, v2, h2 = g.rotate_about_sensor(angle, None, velocities, headings)
        assert v2 is not None and h2 is not None
        np.testing.assert_allclose(g.wrap_angle(np.arctan2(v2[:, 1], v2[:, 0])), h2, atol=1e-12)
    assert g.rotate_about_sensor(1.0) == (None, None, None)


def test_transform_points_rejects_extra_columns() -> None:
    with pytest.raises(ValueError, match="2 or 3 coordinates"):
        g.transform_points(np.eye(4), np.zeros((3, 4)))
