"""SWGMM: density, windings, numerics, sampling, posterior and CLiFF rows."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import integrate
from scipy.stats import multivariate_normal

from egonemo.mixture import SWGMM, wrap_residual

TWO_PI = 2 * math.pi


def make_mix(weights, speed, heading, std_s, std_a, rho, **kwargs) -> SWGMM:
    std_s, std_a, rho = (np.asarray(v, dtype=float) for v in (std_s, std_a, rho))
    cov = np.stack(
        [
            np.stack([std_s**2, rho * std_s * std_a], -1),
            np.stack([rho * std_s * std_a, std_a**2], -1),
        ],
        -2,
    )
    return SWGMM(
        np.asarray(weights, float),
        np.asarray(speed, float),
        np.asarray(heading, float),
        cov,
        **kwargs,
    )


MIXTURES = {
    "broad": (
        [0.5, 0.3, 0.2],
        [1.2, 0.4, 1.6],
        [0.3, 3.0, 5.9],
        [0.3, 0.5, 0.2],
        [0.6, 1.2, 0.4],
        [0.0, 0.3, -0.2],
    ),
    "tight": ([0.7, 0.3], [1.3, 1.0], [0.01, 4.0], [0.02, 0.05], [0.03, 0.08], [0.0, 0.0]),
    "correlated": ([0.6, 0.4], [1.0, 1.4], [6.2, 2.0], [0.3, 0.2], [0.5, 0.3], [0.95, -0.97]),
}


def density(mix: SWGMM, s: float, a: float) -> float:
    return float(mix.log_prob(torch.tensor(s), torch.tensor(a)).exp())


@pytest.mark.parametrize("name", MIXTURES, ids=list(MIXTURES))
def test_density_integrates_to_one(name: str) -> None:
    w, mu_s, mu_a, std_s, std_a, rho = MIXTURES[name]
    mix = make_mix(w, mu_s, mu_a, std_s, std_a, rho)

    def pdf(x: np.ndarray) -> np.ndarray:  # (n, 2) speed, heading -> (n,)
        return (
            mix.log_prob(torch.from_numpy(x[:, 0].copy()), torch.from_numpy(x[:, 1].copy()))
            .exp()
            .numpy()
        )

    lo = min(m - 10 * s for m, s in zip(mu_s, std_s, strict=True))
    hi = max(m + 10 * s for m, s in zip(mu_s, std_s, strict=True))
    # Adaptive Gauss-Kronrod cubature over speed x [0, 2π), split at the component means so no
    # narrow peak falls between nodes.
    peaks = [np.array([s, a]) for s in mu_s for a in mu_a]
    result = integrate.cubature(
        pdf, [lo, 0.0], [hi, TWO_PI], rtol=1e-10, atol=1e-10, points=peaks, max_subdivisions=20_000
    )
    assert result.status == "converged"
    assert result.estimate == pytest.approx(1.0, abs=1e-8)


def brute_force_density(mix: SWGMM, s: float, a: float, windings=range(-1, 2)) -> float:
    """Σ_k w_k Σ_l N([s, μ_a + wrap(a − μ_a) + 2πl]; μ_k, Σ_k) with scipy's bivariate normal."""
    arr = mix.to_numpy()
    total = 0.0
    for k in range(mix.num_components):
        mu = np.array([arr.mean_speed_mps[k], arr.mean_heading_rad[k]])
        resid = (a - mu[1] + math.pi) % TWO_PI - math.pi
        for shift in windings:
            x = np.array([s, mu[1] + resid + TWO_PI * shift])
            total += arr.weights[k] * multivariate_normal(mu, arr.cov[k]).pdf(x)
    return total


@pytest.mark.parametrize("name", MIXTURES, ids=list(MIXTURES))
def test_density_equals_brute_force_sum_over_windings(name: str) -> None:
    mix = make_mix(*MIXTURES[name])
    rng = np.random.default_rng(1)
    for s, a in zip(rng.uniform(-0.5, 2.5, 25), rng.uniform(0, TWO_PI, 25), strict=True):
        assert density(mix, s, a) == pytest.approx(brute_force_density(mix, s, a), rel=1e-9)


def test_three_windings_approximate_the_full_wrap_and_do_not_triple_it() -> None:
    mix = make_mix(*MIXTURES["broad"])
    wide = brute_force_density(mix, 1.0, 0.2, windings=range(-6, 7))
    assert density(mix, 1.0, 0.2) == pytest.approx(wide, rel=1e-6)
    # NeMo-map's legacy bug made all windings identical, tripling p for a tight component.
    tight = make_mix([1.0], [1.3], [1.0], [0.1], [0.1], [0.0])
    single = make_mix([1.0], [1.3], [1.0], [0.1], [0.1], [0.0], windings=(0,))
    assert density(tight, 1.3, 1.0) == pytest.approx(density(single, 1.3, 1.0), rel=1e-12)


def test_windings_must_be_distinct() -> None:
    with pytest.raises(ValueError, match="distinct"):
        make_mix([1.0], [1.0], [0.0], [0.1], [0.1], [0.0], windings=(0, 0, 1))


def test_density_is_invariant_to_heading_plus_two_pi() -> None:
    mix = make_mix(*MIXTURES["correlated"])
    s = torch.tensor([0.3, 1.1, 2.0], dtype=torch.float64)
    a = torch.tensor([0.1, 3.3, 6.2], dtype=torch.float64)
    base = mix.log_prob(s, a)
    for shift in (TWO_PI, -2 * TWO_PI, 7 * TWO_PI):
        torch.testing.assert_close(mix.log_prob(s, a + shift), base, rtol=0, atol=1e-9)


def test_batched_leading_shapes_and_numpy_inputs() -> None:
    rng = np.random.default_rng(0)
    raw = torch.tensor(rng.normal(size=(4, 5, 3, 6)))
    mix = SWGMM.from_raw(raw)
    assert mix.batch_shape == (4, 5) and mix.num_components == 3
    out = mix.log_prob(np.full((4, 5), 1.0), np.zeros((4, 5)))
    assert out.shape == (4, 5)
    # Each batch element agrees with the same mixture evaluated on its own.
    single = SWGMM.from_raw(raw[2, 3])
    assert float(out[2, 3]) == pytest.approx(float(single.log_prob(1.0, 0.0)), rel=1e-12)
    # Broadcasting one mixture over many query velocities.
    many = single.reshape(1).log_prob(torch.linspace(0, 2, 7, dtype=torch.float64), torch.zeros(7))
    assert many.shape == (7,)


def test_from_raw_transforms_by_hand() -> None:
    raw = torch.tensor(
        [[0.0, 0.0, 7.0, 0.0, -40.0, 0.0], [math.log(3.0), 2.0, -1.0, 2.0, 40.0, 1e4]],
        dtype=torch.float64,
    )
    mix = SWGMM.from_raw(raw)
    torch.testing.assert_close(mix.weights, torch.tensor([0.25, 0.75], dtype=torch.float64))
    torch.testing.assert_close(
        mix.mean_speed,
        torch.tensor([math.log(2.0), math.log1p(math.exp(2.0))], dtype=torch.float64),
    )
    torch.testing.assert_close(
        mix.mean_heading, torch.tensor([7.0 - TWO_PI, TWO_PI - 1.0], dtype=torch.float64)
    )
    # log-variances clamped to [-10, 10]: σ = exp(±5); ρ = 0.99 tanh(·).
    torch.testing.assert_close(
        mix.std_heading, torch.tensor([math.exp(-5), math.exp(5)], dtype=torch.float64)
    )
    torch.testing.assert_close(mix.std_speed, torch.tensor([1.0, math.e], dtype=torch.float64))
    torch.testing.assert_close(mix.rho, torch.tensor([0.0, 0.99], dtype=torch.float64))
    flat = SWGMM.from_raw(raw.reshape(12), num_components=2)
    torch.testing.assert_close(flat.weights, mix.weights)
    with pytest.raises(ValueError, match="6 x 4"):
        SWGMM.from_raw(raw.reshape(12), num_components=4)


def test_softplus_speed_keeps_gradient_where_relu_would_not() -> None:
    raw = torch.zeros(1, 6, dtype=torch.float64)
    raw[0, 1] = -3.0  # ReLU would output 0 with zero gradient here
    raw.requires_grad_()
    SWGMM.from_raw(raw).log_prob(1.3, 0.0).backward()
    assert raw.grad is not None and raw.grad[0, 1] != 0


def test_gradients_are_finite_at_extreme_parameters() -> None:
    raw = torch.tensor(
        [
            [50.0, 30.0, 1e3, -30.0, -30.0, 20.0],
            [-50.0, -30.0, -1e3, 30.0, 30.0, -20.0],
            [0.0, 0.0, 0.0, -10.0, -10.0, 8.0],
        ],
        dtype=torch.float32,
        requires_grad=True,
    )
    speeds = torch.tensor([100.0, -5.0, 0.0, 1.3])
    headings = torch.tensor([1e4, -3.0, math.pi, 0.0])
    loss = -SWGMM.from_raw(raw).log_prob(speeds[:, None], headings[:, None]).sum()
    loss.backward()
    assert torch.isfinite(loss)
    assert raw.grad is not None and torch.isfinite(raw.grad).all()


def test_log_prob_is_finite_for_tiny_variances_and_strong_correlation() -> None:
    mix = make_mix([1.0], [1.0], [0.5], [1e-7], [1e-7], [0.999999])
    lp = mix.log_prob(torch.tensor([1.0, 1.0 + 1e-6, 3.0]), torch.tensor([0.5, 0.5, 4.0]))
    assert torch.isfinite(lp).all()
    # At the mean: log N = −log(2π σ_s σ_a √(1−ρ²)).
    expected = -math.log(TWO_PI * 1e-14 * math.sqrt(1 - 0.999999**2))
    assert float(lp[0]) == pytest.approx(expected, rel=1e-9)


def test_fixed_heading_std_variant_matches_its_definition() -> None:
    w, mu_s, mu_a, std_s, std_a, rho = MIXTURES["correlated"]
    mix = make_mix(w, mu_s, mu_a, std_s, std_a, rho)
    fixed = math.radians(20)
    same = make_mix(w, mu_s, mu_a, std_s, [fixed] * 2, [0.0, 0.0])
    s = torch.tensor([0.8, 1.3, 2.0], dtype=torch.float64)
    a = torch.tensor([6.0, 1.9, 0.2], dtype=torch.float64)
    torch.testing.assert_close(mix.log_prob(s, a, heading_std_rad=fixed), same.log_prob(s, a))
    with pytest.raises(ValueError, match="heading_std_rad"):
        mix.log_prob(s, a, heading_std_rad=0.0)


def test_modes_sorted_by_weight() -> None:
    mix = make_mix(
        [0.2, 0.5, 0.3], [1.0, 1.2, 0.7], [0.5, 2.0, 4.0], [0.1] * 3, [0.2] * 3, [0.0] * 3
    )
    modes = mix.modes()
    torch.testing.assert_close(modes.weights, torch.tensor([0.5, 0.3, 0.2], dtype=torch.float64))
    torch.testing.assert_close(modes.speed_mps, torch.tensor([1.2, 0.7, 1.0], dtype=torch.float64))
    torch.testing.assert_close(
        modes.heading_rad, torch.tensor([2.0, 4.0, 0.5], dtype=torch.float64)
    )


def test_sample_matches_moments_and_is_reproducible() -> None:
    mix = make_mix([0.7, 0.3], [1.3, 0.6], [0.05, 3.0], [0.1, 0.1], [0.15, 0.2], [0.5, 0.0])
    speed, heading = mix.sample(40_000, torch.Generator().manual_seed(3))
    assert speed.shape == heading.shape == (40_000,)
    assert float(heading.min()) >= 0 and float(heading.max()) < TWO_PI
    first = wrap_residual(heading - 0.05).abs() < 1.0
    assert float(first.double().mean()) == pytest.approx(0.7, abs=0.01)
    assert float(speed[first].mean()) == pytest.approx(1.3, abs=0.005)
    # Correlation of the first component survives the wrap at the 0/2π seam.
    d_a = wrap_residual(heading[first] - 0.05)
    corr = np.corrcoef(speed[first].numpy(), d_a.numpy())[0, 1]
    assert corr == pytest.approx(0.5, abs=0.02)
    again, _ = mix.sample(40_000, torch.Generator().manual_seed(3))
    torch.testing.assert_close(again, speed)
    batched = SWGMM.from_raw(torch.zeros(2, 3, 4, 6))
    s_b, a_b = batched.sample(5)
    assert s_b.shape == a_b.shape == (5, 2, 3)


def wrapped_gaussian(a: np.ndarray, mean: float, var: float) -> np.ndarray:
    return sum(
        np.exp(-0.5 * (a - mean + TWO_PI * k) ** 2 / var) / math.sqrt(TWO_PI * var)
        for k in range(-4, 5)
    )


@pytest.mark.parametrize("name", ["broad", "correlated"])
def test_product_with_gaussian_matches_grid_multiplication(name: str) -> None:
    mix = make_mix(*MIXTURES[name])
    centre_s, centre_a, var_s, var_a = 1.1, 0.4, 0.15**2, 0.5**2
    # All three copies of the wrapped transition Gaussian: exact up to the winding truncation.
    post = mix.product_with_gaussian(centre_s, centre_a, var_s, var_a, centre_windings=(-1, 0, 1))
    # The grid only normalises the product: the rectangle rule of a smooth density is accurate
    # far below the 1e-3 tolerance at 8 points per conditional std (the correlated case).
    ds, da = 0.008, TWO_PI / 960
    s_grid = np.arange(-1.5, 4.0, ds)
    a_grid = np.arange(0.0, TWO_PI, da)
    S, A = np.meshgrid(s_grid, a_grid, indexing="ij")
    prior = mix.log_prob(torch.tensor(S), torch.tensor(A)).exp().numpy()
    g = np.exp(-0.5 * (S - centre_s) ** 2 / var_s) / math.sqrt(TWO_PI * var_s)
    g = g * wrapped_gaussian(A, centre_a, var_a)
    numeric = prior * g
    numeric /= numeric.sum() * ds * da
    closed = post.log_prob(torch.tensor(S), torch.tensor(A)).exp().numpy()
    assert np.abs(closed - numeric).max() < 1e-3 * numeric.max()
    # Posterior weights (summed over the centre's copies) equal each component's share.
    weights = post.weights.reshape(mix.num_components, 3).sum(-1)
    for k in range(mix.num_components):
        one = make_mix(
            [1.0],
            [mix.mean_speed[k].item()],
            [mix.mean_heading[k].item()],
            [mix.std_speed[k].item()],
            [mix.std_heading[k].item()],
            [mix.rho[k].item()],
        )
        part = one.log_prob(torch.tensor(S), torch.tensor(A)).exp().numpy() * g
        share = mix.weights[k].item() * part.sum() / (prior * g).sum()
        assert weights[k].item() == pytest.approx(share, abs=1e-4)


def test_product_with_nearest_copy_only_errs_by_the_omitted_copies() -> None:
    # A broad component opposite the centre: its far copy of the transition Gaussian matters,
    # and the default (nearest copy, K kept) is off by about that copy's share of the mass.
    mix = make_mix(*MIXTURES["broad"])
    nearest = mix.product_with_gaussian(1.1, 0.4, 0.15**2, 0.5**2)
    exact = mix.product_with_gaussian(1.1, 0.4, 0.15**2, 0.5**2, centre_windings=(-1, 0, 1))
    assert nearest.num_components == 3 and exact.num_components == 9
    s, a = torch.tensor([1.1, 1.0, 1.5]), torch.tensor([0.4, 0.0, 3.5])
    assert torch.allclose(nearest.log_prob(s, a).exp(), exact.log_prob(s, a).exp(), rtol=0.01)
    # With the predictor's tight transition (σ_θ = 0.13 rad) only the broad component
    # (σ_θ = 1.2 rad, far from the centre, posterior weight ~1e-3) still differs.
    tight_n = mix.product_with_gaussian(1.1, 0.4, 0.01**2, 0.13**2)
    tight_e = mix.product_with_gaussian(1.1, 0.4, 0.01**2, 0.13**2, centre_windings=(-1, 0, 1))
    torch.testing.assert_close(tight_n.log_prob(s, a), tight_e.log_prob(s, a), rtol=1e-4, atol=0)


def test_product_with_gaussian_tight_transition_pulls_to_the_centre() -> None:
    # σ_ρ = 0.01 m/s as the predictor uses: the posterior speed is essentially the centre's.
    mix = make_mix([0.5, 0.5], [1.3, 1.0], [0.2, 3.3], [0.2, 0.2], [0.3, 0.3], [0.0, 0.0])
    post = mix.product_with_gaussian(1.2, 0.1, 0.01**2, 0.4**2)
    assert post.mean_speed[0].item() == pytest.approx(1.2 + (1.3 - 1.2) * 1e-4 / (0.04 + 1e-4))
    # Heading: precision-weighted average of 0.2 (var 0.09) and 0.1 (var 0.16).
    assert post.mean_heading[0].item() == pytest.approx(
        (0.2 / 0.09 + 0.1 / 0.16) / (1 / 0.09 + 1 / 0.16)
    )
    assert post.weights[0].item() > 0.999


def test_product_with_gaussian_across_the_seam() -> None:
    mix = make_mix([1.0], [1.0], [6.2], [0.2], [0.2], [0.0])
    post = mix.product_with_gaussian(1.0, 0.1, 0.04, 0.04)
    # Halfway between 6.2 and 0.1 + 2π, wrapped.
    expected = ((6.2 + 0.1 + TWO_PI) / 2) % TWO_PI
    assert post.mean_heading.item() == pytest.approx(expected)


def test_cliff_rows_round_trip_with_padding_and_invalid_components() -> None:
    mix = make_mix([0.6, 0.4], [1.0, 1.5], [0.5, 3.5], [0.2, 0.1], [0.3, 0.4], [0.2, -0.1])
    two = SWGMM(
        torch.stack([mix.weights, torch.tensor([1.0, 0.0], dtype=torch.float64)]),
        torch.stack([mix.mean_speed, torch.tensor([0.8, 0.0], dtype=torch.float64)]),
        torch.stack([mix.mean_heading, torch.tensor([1.0, 0.0], dtype=torch.float64)]),
        torch.stack([mix.cov, torch.stack([mix.cov[0], torch.eye(2, dtype=torch.float64)])]),
    )
    rows = two.to_cliff_rows(np.array([[2.0, 3.0], [-1.0, 0.5]]), min_weight=0.0)
    assert rows.shape == (3, 11)  # the zero-weight padding component is left out
    # Angle-first columns: θ, ρ, c_θθ, c_θρ, c_ρθ, c_ρρ, w.
    np.testing.assert_allclose(rows[0, :9], [2, 3, 0.5, 1.0, 0.09, 0.012, 0.012, 0.04, 0.6])
    bad = np.array([[-1.0, 0.5, 2.0, 1.0, -0.1, 0.0, 0.0, 0.1, 0.5, 1, 1]])  # negative variance
    xy, back = SWGMM.from_cliff_rows(np.vstack([rows, bad]))
    np.testing.assert_allclose(xy, [[2.0, 3.0], [-1.0, 0.5]])
    assert back.num_components == 2
    s, a = torch.tensor([1.1, 0.9]), torch.tensor([0.6, 1.2])
    torch.testing.assert_close(back.log_prob(s, a), two.log_prob(s, a))
    with pytest.raises(ValueError, match=r"\(N, >=9\)"):
        SWGMM.from_cliff_rows(np.zeros((3, 5)))


def test_constructor_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="positive-definite"):
        make_mix([1.0], [1.0], [0.0], [0.1], [0.1], [1.0])
    with pytest.raises(ValueError, match="sum to 1"):
        make_mix([0.5, 0.2], [1.0, 1.0], [0.0, 1.0], [0.1] * 2, [0.1] * 2, [0.0] * 2)
    with pytest.raises(ValueError, match="cov must have shape"):
        SWGMM([1.0], [1.0], [0.0], np.eye(2))


def test_indexing_selects_batch_elements() -> None:
    raw = torch.randn(5, 3, 6, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    mix = SWGMM.from_raw(raw)
    sub = mix[1:3]
    assert sub.batch_shape == (2,)
    torch.testing.assert_close(sub.log_prob(1.0, 2.0), mix.log_prob(1.0, 2.0)[1:3])


def test_log_prob_shapes_that_do_not_broadcast_name_the_shapes() -> None:
    one = np.ones((2, 1))
    mix = make_mix(one, one, 0 * one, 0.3 * one, 0.4 * one, 0 * one)
    with pytest.raises(ValueError, match=r"speed \(3,\) and heading \(3,\) .* batch shape \(2,\)"):
        mix.log_prob(np.ones(3), np.ones(3))
    assert mix.log_prob(np.ones((4, 1)), np.zeros((4, 1))).shape == (4, 2)  # real broadcasts


def test_overflowing_residual_gives_a_tiny_density_not_nan() -> None:
    # u1 = 1e300 / 1e-10 overflows; with ρ = 0, ρ·u1 was 0·inf = NaN.
    mix = make_mix([1.0], [1e300], [0.0], [1e-10], [0.4], [0.0])
    lp = mix.log_prob(
        torch.tensor(1.0, dtype=torch.float64), torch.tensor(0.0, dtype=torch.float64)
    )
    assert not torch.isnan(lp) and lp < -1e300


def test_cliff_component_problems_by_hand() -> None:
    from egonemo.mixture import cliff_component_problems

    good = [0, 0, 1.0, 1.0, 0.2, 0.0, 0.0, 0.05, 0.5]
    rows = np.array(
        [
            good,
            [*good[:8], 0.0],  # weight 0
            [*good[:4], -0.2, *good[5:]],  # negative variance
            [*good[:5], 0.5, 0.5, *good[7:]],  # c² > var_a·var_s
            [*good[:3], math.nan, *good[4:]],  # NaN speed
            [*good[:4], 1e-300, 0.0, 0.0, 1e-300, 0.5],  # det underflows to 0
        ]
    )
    problems = cliff_component_problems(rows).tolist()
    assert problems[0] == "" and problems[1] == "a weight <= 0"
    assert problems[2] == "a variance <= 0" and problems[3].startswith("a determinant <= 0")
    assert problems[4] == "a NaN or infinite value" and problems[5].startswith("a determinant")
    _, mix = SWGMM.from_cliff_rows(rows)
    assert mix.batch_shape == (1,) and int((mix.weights > 0).sum()) == 1
