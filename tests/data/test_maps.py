"""Frequency target, visibility mask, floor estimate and occupancy on hand-made inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from egonemo.data.frequency import (
    WorldHistogram,
    crop_to_bev,
    footprint_histogram,
    normalise_frequency,
)
from egonemo.data.grid import BEV_CELLS, cell_centres, cell_index
from egonemo.data.ground import estimate_ground_z, occupancy_image
from egonemo.data.sequence import Boxes
from egonemo.data.visibility import visibility_mask
from egonemo.geometry import pose_from_xy_yaw


def test_grid_convention() -> None:
    centres = cell_centres()
    assert centres.shape == (BEV_CELLS, BEV_CELLS, 2)
    np.testing.assert_allclose(centres[0, 0], [-9.9, -9.9])
    np.testing.assert_allclose(centres[3, 7], [-10 + 7.5 * 0.2, -10 + 3.5 * 0.2])  # [iy, ix]
    iy, ix = cell_index(np.array([[-9.95, 9.95], [0.0, 0.0]]))
    assert (iy.tolist(), ix.tolist()) == ([99, 50], [0, 50])


@pytest.mark.parametrize(
    ("occupied_only", "expected"),
    [
        # occupied counts 1, 2, 9: std sqrt(38/3) = 3.5590
        (True, [1 / 3.5590, 2 / 3.5590, 1.0]),
        # all nine cells: std sqrt(86/9 - (12/9)^2) = 2.78887
        (False, [1 / 2.78887, 2 / 2.78887, 1.0]),
    ],
    ids=["std-over-occupied", "std-over-all"],
)
def test_frequency_normalisation_and_clipping(occupied_only: bool, expected: list[float]) -> None:
    counts = np.array([[0, 0, 0], [0, 1, 2], [0, 9, 0]], dtype=float)
    scores = normalise_frequency(counts, occupied_only)
    np.testing.assert_allclose([scores[1, 1], scores[1, 2], scores[2, 1]], expected, atol=1e-4)
    assert scores[0, 0] == 0.0
    assert scores.max() == 1.0  # 9 / std > 1 clipped


def test_frequency_constant_histogram_maps_to_one() -> None:
    np.testing.assert_array_equal(normalise_frequency(np.array([[0.0, 3.0, 3.0]])), [[0, 1, 1]])


def _boxes(xy: list[tuple[float, float]], length: float, width: float, yaw: float) -> Boxes:
    n = len(xy)
    return Boxes(
        t_s=np.arange(n, dtype=float),
        frame_id=np.arange(n),
        track_id=np.zeros(n, dtype=np.int64),
        xy_world=np.array(xy, dtype=float),
        yaw_world=np.full(n, yaw),
        length_m=np.full(n, length),
        width_m=np.full(n, width),
        bottom_z_base=np.full(n, -0.7),
    )


def test_footprints_accumulate_per_box_and_follow_yaw() -> None:
    # A 0.5 m x 0.1 m box turned by 90°: 5 cells along y, 1 along x; seen twice.
    hist = footprint_histogram(_boxes([(0.05, 0.05), (0.05, 0.05)], 0.5, 0.1, math.pi / 2))
    assert hist.values.sum() == 10
    iy, ix = np.nonzero(hist.values)
    assert len(set(ix.tolist())) == 1 and len(set(iy.tolist())) == 5
    assert set(hist.values[iy, ix].tolist()) == {2.0}
    centre_x = hist.origin_xy[0] + (ix[0] + 0.5) * 0.1
    assert centre_x == pytest.approx(0.05)
    # A box smaller than a cell still counts once.
    assert footprint_histogram(_boxes([(0.3, 0.3)], 0.01, 0.01, 0.0)).values.sum() == 1


def test_frequency_crop_follows_the_pose() -> None:
    values = np.zeros((400, 400), np.float32)
    values[110, 110] = 1.0  # world cell x, y in [1.0, 1.1)
    scores = WorldHistogram(values, np.array([-10.0, -10.0]), 0.1)
    identity = crop_to_bev(scores, np.eye(4))
    assert identity[55, 55] == pytest.approx(0.25)  # one of the 2x2 sub-cells
    assert identity.sum() == pytest.approx(0.25)
    # Robot turned left by 90°: that world cell is ahead-right, base (1.05, -1.05).
    turned = crop_to_bev(scores, pose_from_xy_yaw(0.0, 0.0, math.pi / 2))
    assert turned[44, 55] == pytest.approx(0.25)
    assert turned.sum() == pytest.approx(0.25)


def test_visibility_mask_of_a_hand_made_scan() -> None:
    # One return 5 m ahead (quadrant bin 0) and one 2 m away at 200° (bin 2); 4 bins of 90°.
    a = math.radians(200)
    points = np.array([[5.0, 0.0, 0.0], [2 * math.cos(a), 2 * math.sin(a), 0.0]])
    mask = visibility_mask(points, num_bins=4)

    def at(x: float, y: float) -> bool:
        iy, ix = cell_index(np.array([[x, y]]))
        return bool(mask[iy[0], ix[0]])

    assert at(4.9, 0.1) and not at(5.1, 0.1)
    assert at(3.5, 3.5) and not at(3.7, 3.5)  # ranges 4.95 and 5.09
    assert not at(0.1, -0.1)  # bin 3 has no return
    assert at(-1.1, -0.5) and not at(-1.9, -0.7)  # ranges 1.21 and 2.02
    assert not at(-0.1, 0.1)  # bin 1 empty


def _room(floor_z: float, rng: np.random.Generator) -> np.ndarray:
    floor = np.column_stack([rng.uniform(-8, 8, (3000, 2)), np.full(3000, floor_z)])
    table = np.column_stack([rng.uniform(1, 2, (400, 2)), np.full(400, floor_z + 0.45)])
    wall = np.column_stack(
        [np.full(800, 6.0), rng.uniform(-5, 5, 800), rng.uniform(floor_z, floor_z + 3, 800)]
    )
    return np.vstack([floor, table, wall])


@pytest.mark.parametrize("with_boxes", [True, False], ids=["box-prior", "points-only"])
def test_ground_estimate(with_boxes: bool) -> None:
    rng = np.random.default_rng(1)
    bottoms = np.array([-0.70, -0.72, -0.69]) if with_boxes else np.zeros(0)
    ground = estimate_ground_z([_room(-0.74, rng), _room(-0.74, rng)], bottoms)
    assert ground == pytest.approx(-0.74, abs=0.01)


def test_occupancy_removes_ground_and_ceiling() -> None:
    g = -0.74
    points = np.array(
        [[1.05, 1.05, g + 0.05], [2.05, 1.05, g + 1.0], [3.05, 1.05, g + 2.6], [12.0, 0.0, g + 1.0]]
    )
    image = occupancy_image(points, g)
    assert image.sum() == 1
    assert image[55, 60]  # x = 2.05 -> ix 60, y = 1.05 -> iy 55


def test_ground_estimate_without_evidence_raises() -> None:
    with pytest.raises(ValueError, match="floor"):
        estimate_ground_z([np.array([[1.0, 0.0, 0.5]])], np.zeros(0))
