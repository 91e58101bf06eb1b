"""The floor, the in-sample ceiling and the frame view, against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats

from egonemo.field import mixture_log_prob
from egonemo.geometry import pose_from_xy_yaw
from egonemo.mixture import SWGMM
from egonemo.yardsticks import (
    RELIABILITY_BINS,
    BaseFrameView,
    SpeedFloor,
    Symmetrised,
    aligned_flow,
    field_heading_log_prob,
    fit_cell_map,
    fit_mixtures,
    gap_closed,
    heading_hdr_mass,
    heading_log_prob,
    heading_spread_deg,
    reliability,
    symmetrised_mixture,
)


def test_floor_is_a_gaussian_speed_times_a_uniform_heading() -> None:
    floor = SpeedFloor(1.2, 0.3)
    speed = np.array([0.0, 1.2, 2.0])
    expected = stats.norm(1.2, 0.3).logpdf(speed) - math.log(2 * math.pi)
    got = floor.log_prob(np.zeros((3, 2)), speed, np.array([0.0, 1.0, 6.0]))
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    # the fixed-heading variant has nothing to sharpen
    np.testing.assert_allclose(floor.log_prob(np.zeros((3, 2)), speed, speed, 0.3), expected)


def test_floor_density_integrates_to_one() -> None:
    floor = SpeedFloor(1.0, 0.25)
    s, a = np.meshgrid(np.linspace(-1.5, 3.5, 801), np.linspace(0, 2 * math.pi, 201))
    p = np.exp(floor.log_prob(np.zeros((s.size, 2)), s.ravel(), a.ravel()))
    total = np.trapezoid(np.trapezoid(p.reshape(s.shape), s[0], axis=1), a[:, 0])
    assert total == pytest.approx(1.0, abs=1e-6)


def test_floor_fit_is_the_sample_mean_and_std() -> None:
    floor = SpeedFloor.fit([1.0, 1.2, 1.4])
    assert floor.mean_speed_mps == pytest.approx(1.2)
    assert floor.std_speed_mps == pytest.approx(math.sqrt(0.08 / 3))
    assert SpeedFloor.fit([0.0, 0.0]).std_speed_mps == 0.02  # floored


def _two_lanes(n: int = 4000, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 4 m × 2 m strip: eastwards in y < 1, westwards above, 0.1 rad heading noise."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([0.0, 0.0], [4.0, 2.0], (n, 2))
    heading = (np.where(xy[:, 1] < 1.0, 0.0, math.pi) + rng.normal(0, 0.1, n)) % (2 * math.pi)
    speed = rng.normal(1.3, 0.1, n)
    return xy, speed, heading


def test_cell_map_learns_each_cells_direction_and_its_spread() -> None:
    xy, speed, heading = _two_lanes()
    cells = fit_cell_map(xy, speed, heading, max_samples_per_cell=200, steps=150)
    assert cells.shape == (2, 4)
    assert (cells.cell_index >= 0).all()
    modes = cells.query(np.array([[0.5, 0.5], [3.5, 1.5]])).modes()
    assert modes.weights[:, 0].min() > 0.6
    east, west = modes.heading_rad[:, 0].tolist()
    assert min(east, 2 * math.pi - east) < 0.05
    assert abs(west - math.pi) < 0.05
    # in-sample NLL ≈ the entropy of N(1.3, 0.1) × N(., 0.1): 2 × ½ log(2πe·0.01)
    nll = -cells.log_prob(xy, speed, heading).mean()
    assert nll == pytest.approx(math.log(2 * math.pi * math.e * 0.01), abs=0.1)


def test_cell_map_falls_back_off_its_cells_and_blends_when_asked() -> None:
    xy, speed, heading = _two_lanes(2000)
    cells = fit_cell_map(xy, speed, heading, steps=60, fallback_weight=0.1)
    far = np.array([[50.0, 50.0]])
    # off the grid: the all-sample mixture only (blended with itself)
    fb = cells.fallback.log_prob(torch.tensor([1.3]), torch.tensor([1.0])).item()
    assert cells.log_prob(far, [1.3], [1.0])[0] == pytest.approx(fb, abs=1e-6)
    # on a cell: 0.9 p_cell + 0.1 p_fallback
    k = cells.cell_index[0, 0]
    p_cell = cells.mixtures[int(k)].log_prob(torch.tensor(1.3), torch.tensor(0.0)).exp().item()
    p_fb = cells.fallback.log_prob(torch.tensor([1.3]), torch.tensor([0.0])).exp().item()
    got = math.exp(cells.log_prob(np.array([[0.5, 0.5]]), [1.3], [0.0])[0])
    assert got == pytest.approx(0.9 * p_cell + 0.1 * p_fb, rel=1e-6)


def test_base_frame_view_moves_positions_and_turns_headings() -> None:
    xy, speed, heading = _two_lanes(2000)
    cells = fit_cell_map(xy, speed, heading, steps=60)
    # a scan at world (2, 1) facing +y: base (x, y) is world (2 - y, 1 + x); base headings are
    # world headings minus 90°
    view = BaseFrameView(cells, pose_from_xy_yaw(2.0, 1.0, math.pi / 2))
    base_xy = np.array([[-0.5, 1.5], [0.5, -1.5]])  # world (0.5, 0.5) and (3.5, 1.5)
    base_heading = np.array([1.5 * math.pi, 0.5 * math.pi])  # world east and west
    got = view.log_prob(base_xy, [1.3, 1.3], base_heading)
    world = cells.log_prob(np.array([[0.5, 0.5], [3.5, 1.5]]), [1.3, 1.3], [0.0, math.pi])
    np.testing.assert_allclose(got, world, atol=1e-9)
    modes = view.query(base_xy).modes()
    np.testing.assert_allclose(modes.heading_rad[:, 0].numpy(), base_heading, atol=0.06)


def test_heading_spread_is_the_weight_averaged_std() -> None:
    mix = SWGMM(
        [0.25, 0.75],
        [1.0, 1.0],
        [0.0, 1.0],
        torch.diag_embed(torch.tensor([[0.1, 0.2**2], [0.1, 0.4**2]], dtype=torch.float64)),
    )
    assert float(heading_spread_deg(mix)) == pytest.approx(math.degrees(0.25 * 0.2 + 0.75 * 0.4))


@pytest.mark.parametrize(
    ("value", "expected"), [(2.0, 0.0), (1.0, 0.5), (0.0, 1.0), (2.5, -0.25)], ids=str
)
def test_gap_closed(value: float, expected: float) -> None:
    assert gap_closed(value, floor=2.0, ceiling=0.0) == pytest.approx(expected)
    assert math.isnan(gap_closed(1.0, floor=1.0, ceiling=1.0))


def test_aligned_flow_by_cell_count_and_resultant() -> None:
    # Cell (0, 0): five samples heading 0 -> R = 1. Cell (1, 0): three at 0 and two at pi ->
    # R = |3 - 2| / 5 = 0.2. Cell (2, 0): four samples at 0, one short of the minimum.
    xy = np.array([[0.5, 0.5]] * 5 + [[1.5, 0.5]] * 5 + [[2.5, 0.5]] * 4)
    heading = np.array([0.0] * 5 + [0.0, 0.0, 0.0, math.pi, math.pi] + [0.0] * 4)
    assert aligned_flow(xy, heading).tolist() == [True] * 5 + [False] * 9
    # Headings 0 and 0.9 rad: R = cos(0.45) = 0.90 >= 0.8; 0 and 1.4 rad: R = cos(0.7) = 0.76.
    pair = np.array([[0.5, 0.5]] * 6)
    assert aligned_flow(pair, np.array([0.0, 0.9] * 3)).all()
    assert not aligned_flow(pair, np.array([0.0, 1.4] * 3)).any()
    assert aligned_flow(np.zeros((0, 2)), np.zeros(0)).shape == (0,)


def test_mixture_fits_grouped_by_size_equal_one_padded_fit() -> None:
    # Sets of 20–150 samples, stored samples first: fitted in groups of similar size. The same
    # sets with an empty first row are not in that form and are fitted in one group padded to
    # the largest set; each set's fit is independent of the others, so the two agree.
    rng = np.random.default_rng(5)
    sizes = np.array([20, 31, 33, 64, 90, 150, 25])
    width = int(sizes.max())
    mask = np.arange(width)[:, None] < sizes[None, :]
    speed = np.where(mask, rng.gamma(4.0, 0.3, mask.shape), 0.0)
    heading = np.where(mask, rng.vonmises(1.0, 3.0, mask.shape) % (2 * math.pi), 0.0)
    grouped = fit_mixtures(speed, heading, mask, steps=40)

    def shifted(x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros_like(x[:1]), x])

    single = fit_mixtures(shifted(speed), shifted(heading), shifted(mask), steps=40)
    for name in ("log_weights", "mean_speed", "mean_heading", "std_speed", "std_heading", "rho"):
        torch.testing.assert_close(getattr(grouped, name), getattr(single, name), rtol=0, atol=1e-9)
    # and the fit is a fit: the largest set's mean speed is near its samples' mean
    assert abs(float((grouped.weights[5] * grouped.mean_speed[5]).sum()) - speed[:, 5].mean()) < 0.1


# ------------------------------------------------------------------ sense and calibration


def _one(speed: float, heading: float, std_s: float, std_a: float, rho: float = 0.0) -> SWGMM:
    cov = [[std_s**2, rho * std_s * std_a], [rho * std_s * std_a, std_a**2]]
    return SWGMM([[1.0]], [[speed]], [[heading]], [[cov]])


def test_heading_marginal_integrates_the_joint_over_speed() -> None:
    """The heading marginal equals the joint density summed over a fine speed grid (numeric
    integration of the correlated, semi-wrapped mixture), and integrates to one over 2π."""
    two = SWGMM(
        [[0.7, 0.3]],
        [[1.2, 0.6]],
        [[0.3, 4.0]],
        [[[[0.04, 0.03], [0.03, 0.5]], [[0.09, -0.05], [-0.05, 1.2]]]],
    )
    headings = np.linspace(0.0, 2 * math.pi, 13)[:-1]
    speeds = np.linspace(-4.0, 6.0, 20001)
    flat = two.expand(len(headings)).reshape(len(headings), 1)  # (12, 1): one per heading
    joint = mixture_log_prob(flat, speeds[None, :], headings[:, None])  # (12, speeds)
    numeric = np.log(np.exp(joint).sum(axis=1) * (speeds[1] - speeds[0]))
    np.testing.assert_allclose(
        heading_log_prob(two, headings[None, :]).reshape(-1), numeric, atol=1e-6
    )
    grid = np.linspace(0.0, 2 * math.pi, 4001)
    total = np.exp(heading_log_prob(two, grid[None, :])).reshape(-1)[:-1].sum() * (
        grid[1] - grid[0]
    )
    assert total == pytest.approx(1.0, abs=1e-3)


def test_symmetrised_mixture_splits_every_mode_with_its_reverse() -> None:
    mix = _one(1.1, 0.5, 0.2, 0.3, rho=0.4)
    sym = symmetrised_mixture(mix)
    np.testing.assert_allclose(sym.weights.numpy(), [[0.5, 0.5]])
    np.testing.assert_allclose(sym.mean_heading.numpy(), [[0.5, 0.5 + math.pi]])
    np.testing.assert_allclose(sym.mean_speed.numpy(), [[1.1, 1.1]])
    np.testing.assert_allclose(sym.rho.numpy(), [[0.4, 0.4]], rtol=1e-6)
    # density at (s, θ) and at (s, θ + π) are equal, and each half the original's
    for s, a in ((1.0, 0.7), (1.3, 3.0)):
        here = float(mixture_log_prob(sym, [s], [a])[0])
        there = float(mixture_log_prob(sym, [s], [a + math.pi])[0])
        assert here == pytest.approx(there, abs=1e-9)
        both = np.exp(mixture_log_prob(mix, [s], [a])[0]) + np.exp(
            mixture_log_prob(mix, [s], [a + math.pi])[0]
        )
        assert np.exp(here) == pytest.approx(0.5 * both, rel=1e-9)


def test_heading_mass_of_a_narrow_mode_is_its_two_sided_normal_tail() -> None:
    """For one narrow heading mode (σ = 10°), the mass of the headings more probable than one
    k σ off the mean is the normal's 2Φ(k) − 1: 0 at the mean, 0.5 at 0.674 σ, 0.9 at 1.645 σ."""
    sd = math.radians(10.0)
    mix = _one(1.0, 2.0, 0.2, sd).expand(4)
    ks = np.array([0.0, 0.6745, 1.6449, 3.0])
    mass = heading_hdr_mass(mix, 2.0 + ks * sd * np.array([1, -1, 1, -1]))
    np.testing.assert_allclose(mass, 2 * stats.norm.cdf(ks) - 1, atol=3e-3)


def test_calibrated_samples_have_uniform_masses_and_overconfident_ones_do_not() -> None:
    """Headings drawn from the predicted mixture fill its 50 % and 90 % regions 50 % and 90 %
    of the time; the same prediction with its mode turned the wrong way covers almost none."""
    rng = np.random.default_rng(0)
    n = 4000
    mean = rng.uniform(0, 2 * math.pi, n)
    sd = math.radians(30.0)
    heading = (mean + rng.normal(0, sd, n)) % (2 * math.pi)
    mixes = SWGMM(
        np.ones((n, 1)),
        np.ones((n, 1)),
        mean[:, None],
        np.tile(np.diag([0.04, sd**2]), (n, 1, 1, 1)),
    )
    counts = np.histogram(heading_hdr_mass(mixes, heading), bins=RELIABILITY_BINS, range=(0, 1))[0]
    levels, shares = reliability(counts)
    assert levels[9] == pytest.approx(0.5) and levels[17] == pytest.approx(0.9)
    assert shares[9] == pytest.approx(0.5, abs=0.03) and shares[17] == pytest.approx(0.9, abs=0.02)
    wrong = heading_hdr_mass(mixes, (heading + math.pi) % (2 * math.pi))
    assert np.mean(wrong <= 0.9) < 0.01


def test_reliability_by_hand() -> None:
    levels, shares = reliability([1, 0, 3, 4])
    np.testing.assert_allclose(levels, [0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(shares, [0.125, 0.125, 0.5, 1.0])


def test_the_floor_has_a_uniform_heading_marginal_and_nothing_to_split() -> None:
    floor = SpeedFloor(1.2, 0.3)
    xy = np.zeros((3, 2))
    np.testing.assert_allclose(
        field_heading_log_prob(floor, xy, [0.0, 1.0, 5.0]), -math.log(2 * math.pi)
    )
    sym = Symmetrised(floor)
    np.testing.assert_allclose(
        sym.log_prob(xy, [1.0, 1.2, 2.0], [0.0, 2.0, 4.0]),
        floor.log_prob(xy, [1.0, 1.2, 2.0], [0.0, 2.0, 4.0]),
    )
