"""Constant velocity and CLiFF-LHMP: exact values, seeds, and the reference's steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from egonemo.predict import GridField
from egonemo.predict.baselines import CliffLHMPConfig, cliff_lhmp, constant_velocity

from .helpers import DT, diag_mixture, straight_walker, uniform_field


def test_constant_velocity_is_exact():
    obs = straight_walker(1.2, 2.0, start=(1.0, 1.0))[None]
    pred = constant_velocity(None, obs, DT, 5, 2)
    n = np.arange(1, 6)[:, None]
    expected = obs[0, -1] + n * 1.2 * DT * np.array([math.cos(2.0), math.sin(2.0)])
    assert pred.shape == (1, 2, 5, 2)
    np.testing.assert_allclose(pred[0, 0], expected, atol=1e-12)
    np.testing.assert_array_equal(pred[0, 0], pred[0, 1])


def _two_way_field():
    return uniform_field(diag_mixture([0.6, 0.4], [1.0, 1.0], [0.5, -0.5], 0.2, 0.4))


def test_cliff_lhmp_same_seed_same_output_different_seed_different():
    obs = np.stack([straight_walker(1.0, 0.0), straight_walker(0.7, 2.0)])
    a = cliff_lhmp(_two_way_field(), obs, DT, 12, 5, CliffLHMPConfig(seed=3))
    b = cliff_lhmp(_two_way_field(), obs, DT, 12, 5, CliffLHMPConfig(seed=3))
    c = cliff_lhmp(_two_way_field(), obs, DT, 12, 5, CliffLHMPConfig(seed=4))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_cliff_lhmp_first_step_by_hand_on_a_sharp_flow(backend):
    # A (nearly) deterministic map: the sampled heading is φ; the blend is worked out by hand.
    phi, beta = 0.8, 1.0
    field = uniform_field(diag_mixture([1.0], [1.5], [phi], 0.2, 1e-9))
    obs = straight_walker(1.0, 0.0)[None]
    pred = cliff_lhmp(field, obs, DT, 2, 1, CliffLHMPConfig(beta=beta, backend=backend))
    lam = math.exp(-beta * phi**2)
    theta = math.atan2(lam * math.sin(phi), lam * math.cos(phi) + (1 - lam))
    x1 = obs[0, -1] + DT * 1.0 * np.array([math.cos(theta), math.sin(theta)])  # observed speed
    assert pred[0, 0, 0] == pytest.approx(x1, abs=1e-9)
    lam2 = math.exp(-beta * (phi - theta) ** 2)
    theta2 = math.atan2(
        lam2 * math.sin(phi) + (1 - lam2) * math.sin(theta),
        lam2 * math.cos(phi) + (1 - lam2) * math.cos(theta),
    )
    assert pred[0, 0, 1] == pytest.approx(x1 + DT * np.array([math.cos(theta2), math.sin(theta2)]))


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_cliff_lhmp_follows_the_reference_steps_with_draws_made_up_front(backend):
    """Step by step in numpy: query, inverse-CDF component, SWGMM.sample's heading, blend, move.

    The generator's stream is, in order, all (H, B) uniforms then all (H, 2, B) normals.
    """
    field = _two_way_field()
    obs = np.stack([straight_walker(1.0, 0.0), straight_walker(0.7, 2.0, start=(2, 2))])
    k, horizon, beta = 4, 6, 1.0
    cfg = CliffLHMPConfig(backend=backend)
    pred = cliff_lhmp(field, obs, DT, horizon, k, cfg, torch.Generator().manual_seed(9))

    gen = torch.Generator().manual_seed(9)
    num_roll = 2 * k
    uniform = torch.rand((horizon, num_roll), generator=gen, dtype=torch.float64).numpy()
    normal = torch.randn((horizon, 2, num_roll), generator=gen, dtype=torch.float64).numpy()
    w = torch.exp(-0.5 * (torch.arange(5, -1, -1, dtype=torch.float64) / 1.5) ** 2)
    steps = np.diff(obs, axis=1)  # (P, 6, 2)
    speed = (w.numpy() * np.linalg.norm(steps, axis=-1)).sum(1) / w.sum().item()
    heading = np.arctan2((w.numpy() * steps[..., 1]).sum(1), (w.numpy() * steps[..., 0]).sum(1))
    pos = np.repeat(obs[:, -1], k, 0)
    speed, heading = np.repeat(speed / DT, k), np.repeat(np.mod(heading, 2 * np.pi), k)
    for t in range(horizon):
        mix = field.query(torch.as_tensor(pos)).to_numpy()
        comp = np.minimum((np.cumsum(mix.weights, -1) <= uniform[t, :, None]).sum(-1), 1)
        rows = np.arange(num_roll)
        sd_a = np.sqrt(mix.cov[rows, comp, 1, 1])
        rho = mix.cov[rows, comp, 0, 1] / np.sqrt(mix.cov[rows, comp, 0, 0]) / sd_a
        sampled = mix.mean_heading_rad[rows, comp] + sd_a * (
            rho * normal[t, 0] + np.sqrt(1 - rho**2) * normal[t, 1]
        )
        lam = np.exp(-beta * ((sampled - heading + np.pi) % (2 * np.pi) - np.pi) ** 2)
        heading = np.arctan2(
            lam * np.sin(sampled) + (1 - lam) * np.sin(heading),
            lam * np.cos(sampled) + (1 - lam) * np.cos(heading),
        )
        pos = pos + DT * speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
        np.testing.assert_allclose(pred[:, :, t].reshape(-1, 2), pos, atol=1e-9)


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_cliff_lhmp_keeps_the_observed_speed_and_samples_components_by_weight(backend):
    field = uniform_field(diag_mixture([0.7, 0.3], [2.0, 2.0], [0.0, math.pi / 2], 0.2, 1e-6))
    obs = straight_walker(1.0, math.pi / 4)[None]
    pred = cliff_lhmp(field, obs, DT, 3, 4000, CliffLHMPConfig(beta=0.0, seed=1, backend=backend))
    step = np.diff(np.concatenate([np.repeat(obs[:, None, -1:], 4000, 1), pred], 2), axis=2)
    np.testing.assert_allclose(np.linalg.norm(step, axis=-1), 1.0 * DT, atol=1e-9)
    # β = 0: λ = 1, the heading is the sample, so the first step shows the component drawn.
    first_east = np.mean(np.abs(step[0, :, 0, 1]) < 1e-3)
    assert first_east == pytest.approx(0.7, abs=0.03)


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_cliff_lhmp_without_support_constant_velocity_or_end(backend):
    field = GridField.uniform(diag_mixture([1.0], [1.0], [2.0]), 1.0, centre_xy=(500.0, 500.0))
    obs = straight_walker(1.0, 0.7)[None]
    cv = cliff_lhmp(field, obs, DT, 6, 3, CliffLHMPConfig(backend=backend))
    np.testing.assert_allclose(cv, constant_velocity(None, obs, DT, 6, 3), atol=1e-12)
    ended = cliff_lhmp(field, obs, DT, 6, 3, CliffLHMPConfig(fallback="end", backend=backend))
    assert np.isnan(ended).all()


def test_constant_velocity_mean_vector_speed_cancels_back_and_forth_jitter() -> None:
    """A person standing at x = 0 observed at ±3 cm: every step is 6 cm long (0.18 m/s at
    3 fps), but the steps cancel, so the mean velocity vector is 0.06 m / 6 steps / Δt."""
    from egonemo.predict.baselines import CVMConfig

    x = torch.tensor([0.03, -0.03] * 3 + [0.03], dtype=torch.float64)  # 7 positions
    obs = torch.stack([x, torch.zeros_like(x)], -1)[None]  # (1, 7, 2)
    paper = constant_velocity(None, obs, DT, horizon=12, k=1)
    robust = constant_velocity(
        None, obs, DT, horizon=12, k=1, config=CVMConfig(observed_speed="mean_vector")
    )
    drift_paper = float(torch.linalg.norm(paper[0, 0, -1] - obs[0, -1]))
    drift_robust = float(torch.linalg.norm(robust[0, 0, -1] - obs[0, -1]))
    assert drift_paper > 3 * drift_robust
    # Uniform weights would give exactly 0.06 m / (6 Δt); the exponential kernel weights the
    # last steps more, so the bound is loose but far below the step-mean's 0.18 m/s.
    assert drift_robust / (12 * DT) < 0.06
