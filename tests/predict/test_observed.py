"""getObservedVelocity: kernels worked out by hand, NaN-padded and too-short histories."""

from __future__ import annotations

import math

import pytest
import torch

from egonemo.predict.observed import VelocityAverage, kernel_weights, observed_velocity


def _t(rows):
    return torch.tensor(rows, dtype=torch.float64)


def test_exponential_speed_and_heading_by_hand():
    # Steps (1, 0) then (0, 2) at dt = 1 s: weights exp(-1/σ) and 1.
    v = observed_velocity(_t([[[0, 0], [1, 0], [1, 2]]]), 1.0, time_scale_s=1.5)
    w = math.exp(-1 / 1.5)
    assert v.speed_mps.item() == pytest.approx((w * 1 + 2) / (w + 1))
    assert v.heading_rad.item() == pytest.approx(math.atan2(2, w))
    assert bool(v.has_velocity.item())


def test_gaussian_kernel_weights():
    w = kernel_weights(3, 0.4, "gaussian", sigma_steps=1.5)
    expected = [math.exp(-4 / (2 * 2.25)), math.exp(-1 / (2 * 2.25)), 1.0]
    assert w.tolist() == pytest.approx(expected)


def test_stationary_steps_carry_no_heading():
    # A pause (zero-length step) must not pull the heading towards 0 rad.
    v = observed_velocity(_t([[[0, 0], [0, 1], [0, 1]]]), 1.0)
    assert v.heading_rad.item() == pytest.approx(math.pi / 2)


def test_nan_padding_equals_a_shorter_history_and_one_point_has_no_velocity():
    padded = _t([[[math.nan, math.nan], [0, 0], [1, 1], [2, 1]]])
    short = padded[:, 1:]
    a, b = observed_velocity(padded, 0.5), observed_velocity(short, 0.5)
    assert a.speed_mps.item() == pytest.approx(b.speed_mps.item())
    assert a.heading_rad.item() == pytest.approx(b.heading_rad.item())
    single = observed_velocity(_t([[[math.nan, math.nan], [3, 4]]]), 0.5, no_history_speed_mps=0.2)
    assert not bool(single.has_velocity.item())
    assert single.speed_mps.item() == 0.2 and single.heading_rad.item() == 0.0


def test_push_equals_recomputing_over_the_longer_history():
    track = _t([[[0, 0], [0.4, 0.1], [0.9, 0.1], [1.2, 0.5]]])
    avg = VelocityAverage.from_history(track[:, :3], 0.333, 1.5)
    step = track[:, 3] - track[:, 2]
    pushed = avg.push(torch.hypot(step[:, 0], step[:, 1]) / 0.333, step / 0.333)
    full = VelocityAverage.from_history(track, 0.333, 1.5)
    for a, b in zip(pushed[:3], full[:3], strict=True):
        torch.testing.assert_close(a, b)


def test_mean_vector_speed_cancels_back_and_forth_steps():
    # Steps (1, 0) then (-1, 0) at dt = 1 s, weights w and 1: the step speeds are both 1, the
    # weighted mean velocity is (w - 1, 0) / (w + 1).
    track = _t([[[0, 0], [1, 0], [0, 0]]])
    w = math.exp(-1 / 1.5)
    assert observed_velocity(track, 1.0).speed_mps.item() == pytest.approx(1.0)
    vec = observed_velocity(track, 1.0, speed_estimate="mean_vector")
    assert vec.speed_mps.item() == pytest.approx((1 - w) / (1 + w))
    assert vec.heading_rad.item() == pytest.approx(math.pi)
    gauss = observed_velocity(track, 1.0, kernel="gaussian", speed_estimate="mean_vector")
    wg = math.exp(-0.5 / 1.5**2)
    assert gauss.speed_mps.item() == pytest.approx((1 - wg) / (1 + wg))


def test_both_speed_estimates_agree_on_a_straight_walk():
    track = _t([[[0, 0], [0.4, 0.3], [0.8, 0.6], [1.2, 0.9]]])
    a = observed_velocity(track, 0.5)
    b = observed_velocity(track, 0.5, speed_estimate="mean_vector")
    assert a.speed_mps.item() == pytest.approx(1.0) and b.speed_mps.item() == pytest.approx(1.0)


def test_mean_vector_speed_of_a_jittering_standing_person_is_small():
    """3 cm noise gives ~0.16 m/s from step speeds, ~0.03 from the mean velocity."""
    gen = torch.Generator().manual_seed(0)
    track = 0.03 * torch.randn(2000, 7, 2, generator=gen, dtype=torch.float64)
    step = observed_velocity(track, 1 / 3).speed_mps.mean().item()
    vec = observed_velocity(track, 1 / 3, speed_estimate="mean_vector").speed_mps.mean().item()
    assert 0.13 < step < 0.19
    assert vec < 0.05


def test_push_keeps_the_mean_vector_speed_equal_to_recomputing():
    track = _t([[[0, 0], [0.4, 0.1], [0.2, 0.1], [0.5, 0.3]]])
    avg = VelocityAverage.from_history(track[:, :3], 0.333, 1.5)
    step = track[:, 3] - track[:, 2]
    pushed = avg.push(torch.hypot(step[:, 0], step[:, 1]) / 0.333, step / 0.333)
    speed, _ = pushed.estimate_after_push("mean_vector")
    full = observed_velocity(track, 0.333, speed_estimate="mean_vector")
    torch.testing.assert_close(speed, full.speed_mps)
    torch.testing.assert_close(pushed.estimate(speed_estimate="mean_vector").speed_mps, speed)


def test_unknown_speed_estimate_is_an_error_naming_it():
    with pytest.raises(ValueError, match="speed_estimate"):
        observed_velocity(_t([[[0, 0], [1, 0]]]), 1.0, speed_estimate="median")  # type: ignore[arg-type]
