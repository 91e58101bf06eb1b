from __future__ import annotations

import pytest

from egonemo.train.module import aux_weight_at, lr_factor


def test_warm_up_is_linear_then_cosine_reaches_the_final_fraction() -> None:
    def factor(step: int) -> float:
        return lr_factor(step, total_steps=11, warmup_steps=2, cosine=True, final_fraction=0.1)

    assert [factor(0), factor(1), factor(2)] == pytest.approx([0.5, 1.0, 1.0])
    # Half way through the 8 decay steps (2 → 10): 0.1 + 0.9 · (1 + cos(π/2)) / 2 = 0.55.
    assert factor(6) == pytest.approx(0.55)
    assert factor(10) == pytest.approx(0.1)
    assert factor(50) == pytest.approx(0.1)


def test_constant_after_warm_up() -> None:
    got = [
        lr_factor(step, total_steps=100, warmup_steps=4, cosine=False, final_fraction=0.0)
        for step in (0, 3, 99)
    ]
    assert got == pytest.approx([0.25, 1.0, 1.0])


def test_auxiliary_weight_fades_to_zero_when_it_only_warms_up() -> None:
    assert [aux_weight_at(s, 2.0, 4) for s in (0, 1, 4, 9)] == pytest.approx([2.0, 1.5, 0.0, 0.0])
    assert aux_weight_at(1000, 2.0, 0) == 2.0  # no fade: the weight throughout
