"""The Bayesian Floor Field baseline against counts, priors and densities worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats

from egonemo.baselines.bff import BayesianFloorField, BFFConfig, FloorGrid, direction_bin
from egonemo.config import ConfigError
from egonemo.field import MoDField
from egonemo.mixture import SWGMM
from egonemo.yardsticks import SpeedFloor

FLOOR = SpeedFloor(1.2, 0.3)
EAST, NORTH = 0.0, math.pi / 2


def six_east_two_north() -> BayesianFloorField:
    """Cell (0.5, 0.5) of a 1 m grid holds 6 east and 2 north headings at walking speed, one
    slow west heading (not counted) and, far away at (4.5, 2.5), one south heading."""
    xy = np.array([[0.5, 0.5]] * 9 + [[4.5, 2.5]])
    heading = np.array([EAST] * 6 + [NORTH] * 2 + [math.pi, 3 * math.pi / 2])
    speed = np.array([1.0] * 8 + [0.1, 1.0])
    return BayesianFloorField.fit(xy, speed, heading, FLOOR, BFFConfig(margin_m=1.0))


def test_hand_counted_cell_is_the_dirichlet_posterior_mean() -> None:
    field = six_east_two_north()
    alpha = 5.0
    expected = np.full(8, alpha / 8 / (alpha + 8))
    expected[0] = (alpha / 8 + 6) / (alpha + 8)  # east
    expected[2] = (alpha / 8 + 2) / (alpha + 8)  # north
    np.testing.assert_allclose(field.posterior(np.array([[0.5, 0.5]]))[0], expected, rtol=1e-15)
    south = np.full(8, (alpha / 8) / (alpha + 1))
    south[6] = (alpha / 8 + 1) / (alpha + 1)
    np.testing.assert_allclose(field.posterior(np.array([[4.2, 2.9]]))[0], south, rtol=1e-15)
    assert field.counts.sum() == 9  # the slow sample is not counted


def test_grid_covers_the_samples_and_the_margin() -> None:
    field = six_east_two_north()
    # x from 0.5 − 1 = −0.5 → origin −1; to 4.5 + 1 = 5.5 → 7 columns. y: −1 … 3.5 → 5 rows.
    assert field.grid == FloorGrid((-1.0, -1.0), 1.0, (5, 7))
    inside = np.array([[-0.9, -0.9], [5.9, 3.9]])
    outside = np.array([[-1.1, 0.0], [6.1, 0.0], [0.0, 4.1], [np.nan, 0.0]])
    assert field.contains(inside).all()
    assert not field.contains(outside).any()


def test_counting_all_samples_with_min_speed_zero() -> None:
    xy = np.zeros((3, 2))
    field = BayesianFloorField.fit(
        xy, np.array([0.0, 0.1, 1.0]), np.zeros(3), FLOOR, BFFConfig(min_speed_mps=0.0)
    )
    assert field.counts[..., 0].sum() == 3


@pytest.mark.parametrize(
    ("heading_deg", "expected_bin"),
    [
        (0.0, 0),
        (22.4, 0),
        (22.6, 1),
        (67.4, 1),
        (67.6, 2),
        (180.0, 4),
        (337.4, 7),
        (337.6, 0),
        (359.0, 0),
        (-10.0, 0),
        (720.0 + 90.0, 2),
    ],
    ids=lambda v: str(v),
)
def test_direction_bin_edges(heading_deg: float, expected_bin: int) -> None:
    assert direction_bin(math.radians(heading_deg)) == expected_bin


def test_fit_counts_headings_in_their_bins() -> None:
    heading = np.radians([22.4, 22.6, 359.0, 200.0])
    field = BayesianFloorField.fit(np.zeros((4, 2)), np.ones(4), heading, FLOOR)
    np.testing.assert_array_equal(field.counts.sum(axis=(0, 1)), [2, 1, 0, 0, 1, 0, 0, 0])


def test_empty_cell_is_the_uniform_prior() -> None:
    field = six_east_two_north()
    np.testing.assert_allclose(field.posterior(np.array([[2.5, 1.5]])), np.full((1, 8), 1 / 8))


def test_outside_the_grid_is_the_uniform_prior_and_scores_as_the_floor() -> None:
    field = six_east_two_north()
    xy = np.array([[50.0, 50.0], [-20.0, 0.0]])
    np.testing.assert_allclose(field.posterior(xy), np.full((2, 8), 1 / 8))
    speed, heading = np.array([0.5, 1.3]), np.array([0.1, 4.0])
    np.testing.assert_allclose(
        field.log_prob(xy, speed, heading), FLOOR.log_prob(xy, speed, heading), rtol=1e-12
    )


def test_non_uniform_prior_array_enters_the_update() -> None:
    xy = np.array([[0.5, 0.5]] * 3)
    grid = FloorGrid((0.0, 0.0), 1.0, (1, 2))
    prior = np.zeros((1, 2, 8))
    prior[0, 0] = [0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]  # a corridor along x
    prior[0, 1] = [0.1, 0.2, 0.3, 0.4, 0.0, 0.0, 0.0, 0.0]
    field = BayesianFloorField.fit(
        xy, np.ones(3), [EAST, EAST, NORTH], FLOOR, prior=prior, grid=grid
    )
    alpha = 5.0
    expected = np.array([alpha * 0.5 + 2, 0, alpha * 0 + 1, 0, alpha * 0.5, 0, 0, 0]) / (alpha + 3)
    np.testing.assert_allclose(field.posterior(np.array([[0.5, 0.5]]))[0], expected, rtol=1e-15)
    # the empty cell keeps its prior
    np.testing.assert_allclose(field.posterior(np.array([[1.5, 0.5]]))[0], prior[0, 1])
    # a bin with neither prior nor counts has zero probability: log density −inf, no warning
    got = field.log_prob(np.array([[0.5, 0.5]]), 1.0, math.radians(135.0))
    assert got[0] == -math.inf


def test_prior_function_of_cell_centres_equals_the_array() -> None:
    grid = FloorGrid((0.0, -1.0), 0.5, (3, 4))

    def towards_origin(centres: np.ndarray) -> np.ndarray:
        # more weight on the direction pointing back to (0, 0), from each cell centre
        b = direction_bin(np.arctan2(-centres[:, 1], -centres[:, 0]))
        out = np.ones((len(centres), 8))
        out[np.arange(len(centres)), b] += 3.0
        normalised: np.ndarray = out / out.sum(1, keepdims=True)
        return normalised

    array = towards_origin(grid.centres()).reshape(3, 4, 8)
    xy = np.array([[0.2, 0.2], [1.7, 0.2]])
    cfg = BFFConfig(cell_m=0.5)
    by_fn = BayesianFloorField.fit(
        xy, np.ones(2), [0.0, 1.0], FLOOR, cfg, towards_origin, grid=grid
    )
    by_array = BayesianFloorField.fit(xy, np.ones(2), [0.0, 1.0], FLOOR, cfg, array, grid=grid)
    np.testing.assert_array_equal(by_fn.cell_posterior, by_array.cell_posterior)
    # cell (row 2, col 0) is centred at (0.25, 0.25): the prior points south-west (bin 5)
    assert by_fn.prior[2, 0].argmax() == 5


def test_exact_log_prob_is_the_speed_prior_times_the_bin_density() -> None:
    field = six_east_two_north()
    p_east = (5 / 8 + 6) / 13
    got = field.log_prob(np.array([[0.5, 0.5]]), 1.0, 0.1)
    expected = stats.norm(1.2, 0.3).logpdf(1.0) + math.log(p_east / (2 * math.pi / 8))
    assert got[0] == pytest.approx(expected, rel=1e-12)
    assert np.isnan(field.log_prob(np.array([[0.5, 0.5]]), 1.0, math.nan)[0])


@pytest.mark.parametrize("heading_std_rad", [None, math.radians(20.0)], ids=["exact", "std20"])
def test_log_density_integrates_to_one(heading_std_rad: float | None) -> None:
    field = six_east_two_north()
    speed = np.linspace(1.2 - 8 * 0.3, 1.2 + 8 * 0.3, 801)
    # 1600 heading midpoints, 200 inside each bin, so the histogram's sum is exact
    width = 2 * math.pi / 1600
    heading = -math.pi / 8 + (np.arange(1600) + 0.5) * width
    s, a = np.meshgrid(speed, heading)
    xy = np.tile([0.5, 0.5], (s.size, 1))
    p = np.exp(field.log_prob(xy, s.ravel(), a.ravel(), heading_std_rad)).reshape(s.shape)
    total = np.trapezoid(p.sum(axis=0) * width, speed)
    assert total == pytest.approx(1.0, abs=1e-6)


def test_fixed_heading_std_is_the_mixture_with_that_std() -> None:
    field = six_east_two_north()
    std = math.radians(20.0)
    weights = field.posterior(np.array([[0.5, 0.5]]))[0]
    speed, heading = 0.9, math.radians(30.0)
    centres = np.arange(8) * 2 * math.pi / 8
    residual = (heading - centres + math.pi) % (2 * math.pi) - math.pi
    heading_density = sum(stats.norm(0, std).pdf(residual + 2 * math.pi * k) for k in (-1, 0, 1))
    expected = math.log(stats.norm(1.2, 0.3).pdf(speed) * (weights * heading_density).sum())
    got = field.log_prob(np.array([[0.5, 0.5]]), speed, heading, heading_std_rad=std)
    assert got[0] == pytest.approx(expected, rel=1e-10)
    assert np.isfinite(field.log_prob(np.zeros((1, 2)), 1.0, math.pi, heading_std_rad=std)).all()


def test_query_is_the_moment_matched_mixture() -> None:
    field = six_east_two_north()
    xy = np.array([[0.5, 0.5], [2.5, 1.5], [99.0, 0.0]])
    mix = field.query(xy)
    assert isinstance(mix, SWGMM)
    assert tuple(mix.batch_shape) == (3,) and mix.num_components == 8
    np.testing.assert_allclose(mix.weights.numpy(), field.posterior(xy), rtol=1e-14)
    np.testing.assert_allclose(mix.mean_heading[0].numpy(), np.arange(8) * math.pi / 4)
    width = 2 * math.pi / 8
    np.testing.assert_allclose(mix.std_heading.numpy(), width / math.sqrt(12.0))
    # a uniform on [−w/2, w/2) has that std
    assert width / math.sqrt(12.0) == pytest.approx(stats.uniform(-width / 2, width).std())
    np.testing.assert_allclose(mix.mean_speed.numpy(), 1.2)
    np.testing.assert_allclose(mix.std_speed.numpy(), 0.3)
    assert torch.all(mix.rho == 0)


def test_bff_likelihood_is_the_mean_bin_probability() -> None:
    field = six_east_two_north()
    xy = np.array([[0.5, 0.5], [0.5, 0.5], [40.0, 0.0]])
    heading = np.array([EAST, math.pi, NORTH])
    expected = ((5 / 8 + 6) / 13 + (5 / 8) / 13 + 1 / 8) / 3
    assert field.likelihood(xy, heading) == pytest.approx(expected, rel=1e-14)


def test_is_a_mod_field() -> None:
    assert isinstance(six_east_two_north(), MoDField)


@pytest.mark.parametrize(
    ("overrides", "field_name"),
    [
        ({"cell_m": 0.0}, "bff.cell_m"),
        ({"num_directions": 1}, "bff.num_directions"),
        ({"num_directions": 8.0}, "bff.num_directions"),
        ({"alpha": 0.0}, "bff.alpha"),
        ({"alpha": math.inf}, "bff.alpha"),
        ({"margin_m": -1.0}, "bff.margin_m"),
        ({"min_speed_mps": math.nan}, "bff.min_speed_mps"),
    ],
    ids=["cell", "one-direction", "float-directions", "alpha-0", "alpha-inf", "margin", "speed"],
)
def test_bad_config_names_the_field(overrides: dict[str, float], field_name: str) -> None:
    with pytest.raises(ConfigError, match=field_name):
        BFFConfig(**overrides)  # type: ignore[arg-type]


def fit_with(**changes: object) -> BayesianFloorField:
    args: dict[str, object] = {
        "xy": np.zeros((2, 2)),
        "speed_mps": np.ones(2),
        "heading_rad": np.zeros(2),
        "speed_prior": FLOOR,
    }
    args.update(changes)
    return BayesianFloorField.fit(**args)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"xy": np.zeros((2, 3))}, r"xy must be positions \(M, 2\)"),
        ({"speed_mps": np.ones(3)}, "speed_mps"),
        ({"heading_rad": np.array([0.0, math.nan])}, "heading_rad has non-finite"),
        ({"xy": np.zeros((0, 2)), "speed_mps": [], "heading_rad": []}, "pass grid="),
        ({"prior": np.ones((2, 2, 8))}, r"expected \(3, 3, 8\)"),
        ({"prior": -np.ones((3, 3, 8))}, "non-negative"),
        ({"prior": np.zeros((3, 3, 8))}, "sums to 0 in 9 cell"),
        ({"prior": lambda c: np.ones((len(c), 4))}, r"expected \(9, 8\)"),
        ({"grid": FloorGrid((0.0, 0.0), 0.5, (2, 2))}, "differs from cfg.cell_m"),
        ({"speed_prior": 1.2}, "SpeedFloor"),
    ],
    ids=[
        "xy",
        "speed",
        "heading",
        "empty",
        "prior-shape",
        "prior-neg",
        "prior-zero",
        "prior-fn",
        "grid-cell",
        "speed-prior",
    ],
)
def test_bad_fit_inputs_are_named(changes: dict[str, object], message: str) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        fit_with(**changes)


def test_fit_on_an_explicit_grid_with_no_samples_is_the_prior() -> None:
    grid = FloorGrid((0.0, 0.0), 1.0, (2, 2))
    field = fit_with(xy=np.full((1, 2), 10.0), speed_mps=[1.0], heading_rad=[0.0], grid=grid)
    assert field.counts.sum() == 0  # the sample lies outside the grid
    np.testing.assert_allclose(field.cell_posterior, 1 / 8)


def test_bad_query_inputs_are_named() -> None:
    field = six_east_two_north()
    with pytest.raises(ValueError, match="log_prob needs positions"):
        field.log_prob(np.zeros((3, 2)), np.ones(2), np.zeros(3))
    with pytest.raises(ValueError, match="heading_std_rad must be finite"):
        field.log_prob(np.zeros((1, 2)), 1.0, 0.0, heading_std_rad=0.0)
    with pytest.raises(ValueError, match=r"xy must be positions"):
        field.posterior(np.zeros(2))
    with pytest.raises(ValueError, match="likelihood needs"):
        field.likelihood(np.zeros((2, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        field.likelihood(np.zeros((1, 2)), [math.inf])
