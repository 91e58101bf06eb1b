from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import torch

from egonemo.data.dataset import to_item
from egonemo.data.records import ScanRecord
from egonemo.model.augment import random_yaw, rotate_sample
from egonemo.model.batch import ScanSample, collate
from egonemo.model.bev import BEVGrid
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig
from egonemo.train.data import to_sample

GRID = BEVGrid()


def _sample() -> ScanSample:
    score = torch.zeros(100, 100)
    score[50, 75] = 0.7  # the cell centred at (x, y) = (5.1, 0.1)
    visible = torch.zeros(100, 100, dtype=torch.bool)
    visible[:, 50:] = True  # x > 0 visible
    return ScanSample(
        points=torch.tensor([[1.0, 0.0, 0.3, 0.5], [2.0, 3.0, -0.7, 0.1]]),
        motion=torch.tensor([[4.0, 0.0, 1.2, 0.0], [0.0, -2.0, 0.8, 6.0]]),
        frequency_score=score,
        visible=visible,
    )


def test_quarter_turn_by_hand() -> None:
    out = rotate_sample(_sample(), math.pi / 2, GRID)
    torch.testing.assert_close(out.points[:, :2], torch.tensor([[0.0, 1.0], [-3.0, 2.0]]))
    torch.testing.assert_close(out.points[:, 2:], _sample().points[:, 2:])  # z, i untouched
    torch.testing.assert_close(out.motion[:, :2], torch.tensor([[0.0, 4.0], [2.0, 0.0]]))
    torch.testing.assert_close(
        out.motion[:, 3], torch.tensor([math.pi / 2, 6.0 + math.pi / 2 - 2 * math.pi])
    )
    assert out.frequency_score is not None and out.visible is not None
    # (5.1, 0.1) turns to (-0.1, 5.1): the cell ix 49, iy 75.
    assert out.frequency_score[75, 49].item() == pytest.approx(0.7)
    assert out.frequency_score.sum().item() == pytest.approx(0.7)
    assert out.visible[50:, :].all() and not out.visible[:50, :].any()  # y > 0 now visible
    assert out.frequency_valid is not None and out.frequency_valid.all()


def test_oblique_turn_loses_the_corners_and_round_trips() -> None:
    out = rotate_sample(_sample(), math.pi / 4, GRID)
    assert out.frequency_valid is not None
    # The rotated square keeps an octagon of area 2(√2 − 1) ≈ 0.828 of the crop.
    invalid = 1 - out.frequency_valid.float().mean().item()
    assert invalid == pytest.approx(1 - 2 * (math.sqrt(2) - 1), abs=0.01)
    back = rotate_sample(out, -math.pi / 4, GRID)
    torch.testing.assert_close(back.points, _sample().points)
    torch.testing.assert_close(back.motion[:, :3], _sample().motion[:, :3])
    torch.testing.assert_close(
        torch.cos(back.motion[:, 3]), torch.cos(_sample().motion[:, 3]), atol=1e-6, rtol=0
    )
    batch = collate([out, _sample()])  # a rotated and an unrotated scan
    assert batch.frequency_valid is not None
    assert batch.frequency_valid[1].all() and not batch.frequency_valid[0].all()


def test_random_yaw_is_reproducible_and_in_range() -> None:
    a = [random_yaw(torch.Generator().manual_seed(i)) for i in range(50)]
    b = [random_yaw(torch.Generator().manual_seed(i)) for i in range(50)]
    assert a == b and all(0 <= y < 2 * math.pi for y in a)


def test_points_and_samples_leaving_the_crop_are_dropped() -> None:
    sample = ScanSample(
        points=torch.tensor([[9.5, 9.5, 0.0], [1.0, 0.0, 0.0]]),
        motion=torch.tensor([[0.0, 2.0, 1.0, 0.0], [-9.5, 9.5, 1.0, 0.0]]),
    )
    out = rotate_sample(sample, math.pi / 4, GRID)  # (±9.5, 9.5) turn to 13.4 m away
    torch.testing.assert_close(out.points, torch.tensor([[0.5**0.5, 0.5**0.5, 0.0]]))
    torch.testing.assert_close(out.motion[:, :2], torch.tensor([[-(2.0**0.5), 2.0**0.5]]))
    assert out.frequency_valid is None  # no score map, no mask


def _record() -> ScanRecord:
    """Labelled cells along x = 5.1 m, the half x > 0 visible, a few points and samples."""
    frequency = np.zeros((100, 100), np.float32)
    frequency[40:60, 75] = 0.6
    visibility = np.zeros((100, 100), bool)
    visibility[:, 50:] = True
    rng = np.random.default_rng(0)
    return ScanRecord(
        sequence="s",
        frame_id=0,
        t_s=0.0,
        world_T_base=np.eye(4),
        points=np.column_stack([rng.uniform(-6, 6, (200, 2)), np.zeros((200, 2))]).astype(
            np.float32
        ),
        sample_xy=np.array([[5.1, 0.1], [-2.0, 1.0]], np.float32),
        sample_speed_mps=np.array([1.2, 0.1], np.float32),
        sample_heading_rad=np.array([0.0, 3.0], np.float32),
        sample_t_s=np.zeros(2),
        sample_track_id=np.zeros(2, np.int64),
        frequency=frequency,
        visibility=visibility,
        occupancy=np.zeros((100, 100), bool),
        ground_z_m=0.0,
    )


@pytest.mark.parametrize("name", ["motion-gs-freq", "motion-gs-freq-pu", "motion-gs-freq-pni"])
def test_frequency_loss_ignores_the_cells_a_rotation_leaves_unlabelled(
    name: str, make_config: Callable[..., EgoNeMoConfig]
) -> None:
    cfg = make_config(name)
    model = EgoNeMo(cfg.model).eval()
    item = to_item(_record(), math.pi / 4, None)
    assert not item.frequency_valid[0, 0] and item.frequency_valid[50, 50]
    batch = collate([to_sample(item)])
    with torch.no_grad():
        outputs = model(batch)

    def loss(frequency: torch.Tensor, valid: torch.Tensor) -> float:
        scan = to_sample(item._replace(frequency=frequency, frequency_valid=valid))
        return model.compute_losses(outputs, collate([scan]), cfg.loss).frequency.item()

    def positive_at(iy: int, ix: int) -> torch.Tensor:
        frequency = item.frequency.clone()
        frequency[iy, ix] = 0.9  # a positive where there was none
        return frequency

    mask, everything = item.frequency_valid, torch.ones(100, 100, dtype=torch.bool)
    base = loss(item.frequency, mask)
    assert loss(positive_at(0, 0), mask) == base  # a corner: no label, not in the loss
    assert loss(positive_at(50, 50), mask) != base  # the centre is labelled
    unmasked = loss(item.frequency, everything)
    assert loss(positive_at(0, 0), everything) != unmasked  # without the mask it would count
