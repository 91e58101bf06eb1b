"""Poses, frames and angles.

Every pose is a homogeneous 4x4 array ``a_T_b`` that maps coordinates in frame ``b`` into
frame ``a`` (``p_a = a_T_b @ p_b``); planar (SE(2)) poses are 4x4 arrays whose rotation is a
yaw about +z. All functions broadcast over leading dimensions, so ``(T, 4, 4)`` stacks of poses
work wherever one pose does. Quaternions are ``(x, y, z, w)``, the order JRDB's odometry and
scipy use. Headings are radians in [0, 2π), counter-clockwise from +x.

General 3D rotations go through :class:`scipy.spatial.transform.Rotation`; only the yaw-only
and rigid-transform algebra (a handful of lines each) is written here, so that it stays
vectorised over pose stacks without per-pose objects.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

FloatArray = npt.NDArray[np.floating]

TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------- angles


def wrap_angle(angle_rad: npt.ArrayLike) -> FloatArray:
    """Wrap angles to [0, 2π)."""
    wrapped = np.mod(np.asarray(angle_rad, dtype=float), TWO_PI)
    # np.mod can return exactly 2π for tiny negative inputs (rounding); fold it back to 0.
    return np.where(wrapped >= TWO_PI, 0.0, wrapped)


def wrap_to_pi(angle_rad: npt.ArrayLike) -> FloatArray:
    """Wrap angles to [-π, π); use it for differences of headings."""
    return wrap_angle(np.asarray(angle_rad, dtype=float) + math.pi) - math.pi


def angle_difference(a_rad: npt.ArrayLike, b_rad: npt.ArrayLike) -> FloatArray:
    """Signed smallest rotation from ``b`` to ``a``, in [-π, π)."""
    return wrap_to_pi(np.asarray(a_rad, dtype=float) - np.asarray(b_rad, dtype=float))


def circular_mean(
    angles_rad: npt.ArrayLike,
    weights: npt.ArrayLike | None = None,
    axis: int | None = None,
) -> FloatArray:
    """Weighted circular mean in [0, 2π) along ``axis`` (all elements when ``None``).

    The mean of the unit vectors; where they cancel exactly (e.g. 0 and π with equal weights)
    the result is the angle of a zero vector, 0.
    """
    angles = np.asarray(angles_rad, dtype=float)
    w = np.ones_like(angles) if weights is None else np.broadcast_to(weights, angles.shape)
    s = np.sum(w * np.sin(angles), axis=axis)
    c = np.sum(w * np.cos(angles), axis=axis)
    return wrap_angle(np.arctan2(s, c))


# --------------------------------------------------------------------------- rotations


def rotation_z(yaw_rad: npt.ArrayLike) -> FloatArray:
    """Rotation matrices about +z, shape ``(..., 3, 3)``."""
    yaw = np.asarray(yaw_rad, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    zeros, ones = np.zeros_like(yaw), np.ones_like(yaw)
    rows = [
        np.stack([c, -s, zeros], axis=-1),
        np.stack([s, c, zeros], axis=-1),
        np.stack([zeros, zeros, ones], axis=-1),
    ]
    return np.stack(rows, axis=-2)


def yaw_from_quaternion(quat_xyzw: npt.ArrayLike) -> FloatArray:
    """Yaw in [0, 2π) of quaternions ``(..., 4)`` in (x, y, z, w) order.

    For a rotation that is not yaw-only this is the heading of the rotated +x axis projected on
    the ground plane (the z of a ZYX Euler decomposition). Quaternions need not be normalised.
    """
    q = np.asarray(quat_xyzw, dtype=float)
    if q.shape[-1] != 4:
        raise ValueError(f"quaternion must have 4 components (x, y, z, w), got shape {q.shape}")
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # Homogeneous in q (w² + x² − y² − z² rather than 1 − 2(y² + z²)), so any norm works.
    return wrap_angle(np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z))


def quaternion_from_yaw(yaw_rad: npt.ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` in (x, y, z, w) order for rotations about +z."""
    half = 0.5 * np.asarray(yaw_rad, dtype=float)
    zeros = np.zeros_like(half)
    return np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1)


def yaw_from_pose(a_T_b: npt.ArrayLike) -> FloatArray:
    """Yaw in [0, 2π) of the rotation of poses ``(..., 4, 4)`` (heading of the b-frame +x axis)."""
    pose = np.asarray(a_T_b, dtype=float)
    return wrap_angle(np.arctan2(pose[..., 1, 0], pose[..., 0, 0]))


# --------------------------------------------------------------------------- poses


def pose_from_xy_yaw(
    x_m: npt.ArrayLike, y_m: npt.ArrayLike, yaw_rad: npt.ArrayLike, z_m: npt.ArrayLike = 0.0
) -> FloatArray:
    """Planar poses ``(..., 4, 4)``: rotation ``yaw`` about +z, then translation (x, y, z)."""
    x, y, yaw, z = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (x_m, y_m, yaw_rad, z_m))
    )
    pose = np.zeros((*x.shape, 4, 4))
    pose[..., :3, :3] = rotation_z(yaw)
    pose[..., 0, 3], pose[..., 1, 3], pose[..., 2, 3] = x, y, z
    pose[..., 3, 3] = 1.0
    return pose


def pose_from_translation_quaternion(
    translation_m: npt.ArrayLike, quat_xyzw: npt.ArrayLike
) -> FloatArray:
    """Poses ``(..., 4, 4)`` from translations ``(..., 3)`` and quaternions ``(..., 4)``, xyzw."""
    t = np.asarray(translation_m, dtype=float)
    q = np.asarray(quat_xyzw, dtype=float)
    if t.shape[-1] != 3 or q.shape[-1] != 4:
        raise ValueError(
            f"expected translation (..., 3) and quaternion (..., 4), got {t.shape}, {q.shape}"
        )
    norm = np.linalg.norm(q, axis=-1)
    if np.any(norm < 1e-9):
        raise ValueError("quaternion has zero norm; expected a rotation (x, y, z, w)")
    lead = np.broadcast_shapes(t.shape[:-1], q.shape[:-1])
    rot = Rotation.from_quat(np.broadcast_to(q, (*lead, 4)).reshape(-1, 4)).as_matrix()
    pose = np.zeros((*lead, 4, 4))
    pose[..., :3, :3] = rot.reshape(*lead, 3, 3)
    pose[..., :3, 3] = np.broadcast_to(t, (*lead, 3))
    pose[..., 3, 3] = 1.0
    return pose


def quaternion_from_pose(a_T_b: npt.ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` (x, y, z, w) of the rotations of poses ``(..., 4, 4)``."""
    pose = np.asarray(a_T_b, dtype=float)
    lead = pose.shape[:-2]
    quat = Rotation.from_matrix(pose[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    return np.asarray(quat.reshape(*lead, 4))


def compose(a_T_b: npt.ArrayLike, b_T_c: npt.ArrayLike) -> FloatArray:
    """``a_T_c = a_T_b @ b_T_c``, broadcasting over leading dimensions."""
    return np.asarray(np.matmul(np.asarray(a_T_b, dtype=float), np.asarray(b_T_c, dtype=float)))


def invert(a_T_b: npt.ArrayLike) -> FloatArray:
    """``b_T_a`` for rigid poses ``(..., 4, 4)``, in closed form (Rᵀ, -Rᵀt)."""
    pose = np.asarray(a_T_b, dtype=float)
    if pose.shape[-2:] != (4, 4):
        raise ValueError(f"expected poses of shape (..., 4, 4), got {pose.shape}")
    rot_t = np.swapaxes(pose[..., :3, :3], -1, -2)
    inv = np.zeros_like(pose)
    inv[..., :3, :3] = rot_t
    inv[..., :3, 3] = -np.einsum("...ij,...j->...i", rot_t, pose[..., :3, 3])
    inv[..., 3, 3] = 1.0
    return inv


def transform_points(a_T_b: npt.ArrayLike, points_b: npt.ArrayLike) -> FloatArray:
    """Map points ``(..., N, 3)`` (or planar ``(..., N, 2)`` at z = 0) from frame b to frame a.

    Extra columns beyond xyz (e.g. intensity) are not accepted: pass ``points[:, :3]``.
    A planar input returns planar output (the z of the result is dropped).
    """
    pose = np.asarray(a_T_b, dtype=float)
    pts = np.asarray(points_b, dtype=float)
    dim = pts.shape[-1]
    if dim not in (2, 3):
        raise ValueError(
            f"points must have 2 or 3 coordinates in the last axis, got shape {pts.shape}"
        )
    rot = pose[..., :dim, :dim]
    trans = pose[..., None, :dim, 3]
    return np.asarray(np.matmul(pts, np.swapaxes(rot, -1, -2)) + trans)


def transform_vectors(a_T_b: npt.ArrayLike, vectors_b: npt.ArrayLike) -> FloatArray:
    """Rotate free vectors (velocities) ``(..., N, 2|3)`` from frame b to a (no translation)."""
    pose = np.asarray(a_T_b, dtype=float)
    vec = np.asarray(vectors_b, dtype=float)
    dim = vec.shape[-1]
    return np.asarray(np.matmul(vec, np.swapaxes(pose[..., :dim, :dim], -1, -2)))


def transform_headings(a_T_b: npt.ArrayLike, headings_b_rad: npt.ArrayLike) -> FloatArray:
    """Headings ``(..., N)`` in frame b expressed in frame a (adds each pose's yaw), in [0, 2π).

    ``a_T_b`` is one pose ``(4, 4)`` or a stack ``(..., 4, 4)`` matching the headings' leading axes.
    """
    return wrap_angle(np.asarray(headings_b_rad, dtype=float) + yaw_from_pose(a_T_b)[..., None])


def rotate_about_sensor(
    angle_rad: float,
    points_xy: npt.ArrayLike | None = None,
    velocities_xy: npt.ArrayLike | None = None,
    headings_rad: npt.ArrayLike | None = None,
) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    """Rotate points, velocity vectors and headings together by ``angle_rad`` about the sensor's z.

    Used for azimuth augmentation: geometry and motion turn as one rigid body, so a person
    walking along a wall still walks along it. Points may carry extra columns beyond x, y
    (z, intensity...), which are kept unchanged. Returns the rotated inputs (``None`` stays).
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    rot = np.array([[c, -s], [s, c]])

    def _rotate_xy(arr: npt.ArrayLike) -> FloatArray:
        out = np.array(arr, dtype=float, copy=True)
        out[..., :2] = out[..., :2] @ rot.T
        return out

    points = None if points_xy is None else _rotate_xy(points_xy)
    velocities = None if velocities_xy is None else _rotate_xy(velocities_xy)
    headings = None if headings_rad is None else wrap_angle(np.asarray(headings_rad) + angle_rad)
    return points, velocities, headings
