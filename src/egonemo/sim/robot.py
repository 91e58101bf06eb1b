"""The robot: parked somewhere, or driving a collision-free route through the layout.

A driving robot picks random waypoints among the cells with enough clearance and follows the
shortest path to each (a distance field on the grid of those cells), at a constant speed drawn
per sequence and with a bounded turn rate. Its pose at every frame becomes the odometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from egonemo.config import ConfigError
from egonemo.geometry import FloatArray
from egonemo.sim.navigation import WalkGrid, flow_field, grid_graph


@dataclass(frozen=True)
class RobotConfig:
    """The robot's motion and the height of its base frame."""

    stationary_prob: float = 0.5
    """Probability that the robot stands still for a whole sequence."""
    speed_range_mps: tuple[float, float] = (0.3, 1.0)
    """Driving speed, drawn per sequence."""
    clearance_m: float = 0.45
    """Extra clearance beyond a body radius the robot keeps from walls and obstacles."""
    max_turn_rate_rps: float = 0.8
    """Largest yaw rate while driving."""
    base_height_range_m: tuple[float, float] = (0.72, 0.76)
    """Height of the base (label) frame above the floor, drawn per sequence."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.stationary_prob <= 1.0:
            raise ConfigError("robot.stationary_prob: expected a probability in [0, 1]")
        lo, hi = self.speed_range_mps
        if not 0.0 < lo <= hi:
            raise ConfigError("robot.speed_range_mps: expected 0 < low <= high")
        if not 0.3 <= self.base_height_range_m[0] <= self.base_height_range_m[1] <= 2.0:
            raise ConfigError("robot.base_height_range_m: expected 0.3 <= low <= high <= 2")


def plan_robot(
    grid: WalkGrid, cfg: RobotConfig, n_frames: int, dt_s: float, rng: np.random.Generator
) -> FloatArray:
    """(T, 3) robot x, y, yaw per frame in the scene frame."""
    roomy = grid.clearance_m >= cfg.clearance_m
    if not roomy.any():
        roomy = grid.clearance_m >= grid.clearance_m.max() - 1e-9
    gx, gy = grid.cell_centres()
    cells = np.flatnonzero(roomy.reshape(-1))
    # start near the middle of the layout, as a recording would
    centre = np.array([gx[roomy].mean(), gy[roomy].mean()])
    d = np.hypot(gx.reshape(-1)[cells] - centre[0], gy.reshape(-1)[cells] - centre[1])
    near = cells[np.argsort(d, kind="stable")[: max(1, cells.size // 4)]]
    k = int(near[rng.integers(near.size)])
    xy = np.array([gx.reshape(-1)[k], gy.reshape(-1)[k]])
    yaw = rng.uniform(0, 2 * math.pi)
    poses = np.zeros((n_frames, 3))
    if rng.random() < cfg.stationary_prob:
        poses[:] = (xy[0], xy[1], yaw)
        return poses
    speed = rng.uniform(*cfg.speed_range_mps)
    robot_grid = replace(grid, free=roomy, graph=grid_graph(roomy, grid.resolution_m))
    # waypoints only where the robot can get to from its start
    reachable = np.isfinite(flow_field(robot_grid, xy, 0.1).distance_m).reshape(-1)
    cells = cells[reachable[cells]]
    if cells.size < 10:  # boxed in: stay parked
        poses[:] = (xy[0], xy[1], yaw)
        return poses
    field = None
    goal = xy
    for t in range(n_frames):
        if field is None or np.hypot(*(goal - xy)) < 0.5:
            j = int(cells[rng.integers(cells.size)])
            goal = np.array([gx.reshape(-1)[j], gy.reshape(-1)[j]])
            field = flow_field(robot_grid, goal, 0.3)
        direction = robot_grid.sample(field.direction, xy[None])[0]
        if np.hypot(*direction) < 1e-6:
            field = None  # unreachable from here: pick another waypoint
        else:
            want = math.atan2(direction[1], direction[0])
            turn = math.remainder(want - yaw, 2 * math.pi)
            max_turn = cfg.max_turn_rate_rps * dt_s
            yaw = (yaw + max(-max_turn, min(max_turn, turn))) % (2 * math.pi)
            # slow down while turning hard, drive along the current heading
            v = speed * max(0.2, math.cos(turn))
            step = v * dt_s * np.array([math.cos(yaw), math.sin(yaw)])
            if robot_grid.is_free((xy + step)[None])[0]:
                xy = xy + step
        poses[t] = (xy[0], xy[1], yaw)
    return poses
