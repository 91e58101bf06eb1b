from __future__ import annotations

import math

import pytest
import torch

from egonemo.model.augment import random_yaw, rotate_sample
from egonemo.model.batch import ScanSample, collate
from egonemo.model.bev import BEVGrid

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
