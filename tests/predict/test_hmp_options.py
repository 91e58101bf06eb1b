"""EgoNeMo-HMP's options beyond the paper's reading: the observed speed, the
stop-aware start, the map's own mode velocity, querying outside the map's support."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from egonemo.predict import GridField, HMPConfig, predict_trajectories, rollout_hmp
from egonemo.predict.observed import observed_velocity

from .helpers import DT, diag_mixture, straight_walker, uniform_field

BACKENDS = ["numba", "torch"]


def jittering_stander(num: int = 1, noise_m: float = 0.03, seed: int = 0) -> np.ndarray:
    """``(num, 7, 2)`` histories of people standing at (1, 2) with Gaussian position noise."""
    rng = np.random.default_rng(seed)
    return np.array([1.0, 2.0]) + rng.normal(0.0, noise_m, (num, 7, 2))


def nowhere_field() -> GridField:
    """A map with support nowhere near the walkers: every step falls back."""
    return GridField.uniform(diag_mixture([1.0], [1.0], [2.0]), 1.0, centre_xy=(500.0, 500.0))


# --- observed speed -------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_mean_vector_speed_keeps_a_jittering_stander_nearly_in_place(backend):
    obs = jittering_stander(50)
    drift = {}
    for est in ("step_mean", "mean_vector"):
        cfg = HMPConfig(observed_speed=est, start="paper", backend=backend)
        pred = predict_trajectories(nowhere_field(), obs, DT, 12, 1, cfg)  # constant velocity
        drift[est] = np.linalg.norm(pred[:, 0, -1] - obs[:, -1], axis=-1)
        v = observed_velocity(torch.as_tensor(obs), DT, speed_estimate=est).speed_mps.numpy()
        np.testing.assert_allclose(drift[est], 12 * DT * v, rtol=1e-9)
    assert drift["step_mean"].mean() > 0.4  # about 0.6 m: step speeds add up the noise
    assert drift["mean_vector"].mean() < 0.2


def test_observed_speed_changes_nothing_for_a_straight_walker():
    field = uniform_field(diag_mixture([0.6, 0.4], [1.2, 1.0], [0.4, -0.4]))
    obs = straight_walker(1.1, 0.2)[None]
    a = predict_trajectories(field, obs, DT, 12, 2, HMPConfig(observed_speed="step_mean"))
    b = predict_trajectories(field, obs, DT, 12, 2, HMPConfig(observed_speed="mean_vector"))
    np.testing.assert_allclose(a, b, atol=1e-9)


# --- the map's mode velocity ----------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_map_mode_velocity_turns_onto_a_broad_mode_without_overshoot(backend):
    # θ_t = θ_obs + κ(Δ)Δ with Δ = θ_M − θ_obs, κ ≤ 1 and θ_M fixed: θ_t stays between the
    # (lagging) observed heading and the map's mode. (The literal appendix anchor overshoots
    # here: test_hmp.py::test_map_mode_velocity_settles_with_the_appendix_anchor.)
    phi = 0.6
    field = uniform_field(diag_mixture([1.0], [1.2], [phi], 0.2, 0.3))
    obs = straight_walker(1.0, 0.0)[None]
    cfg = HMPConfig(mode_velocity="map", backend=backend)
    r = rollout_hmp(field, obs, DT, 60, 1, cfg)
    heading = r.heading_rad[0, 0].numpy()
    assert heading.max() <= phi + 1e-9  # never past the mode
    assert np.all(np.diff(heading) >= -1e-12)  # monotone turn
    assert heading[-1] == pytest.approx(phi, abs=1e-3)
    np.testing.assert_allclose(r.speed_mps[0, 0].numpy(), 1.2)  # the map's speed at once


# --- outside the map's support --------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_outside_crop_query_keeps_following_the_map(backend):
    # A 2 m square of flow at 1 rad; the walker leaves it along +x after one step. GridField
    # answers outside with its nearest cell, so "query" keeps turning onto the flow.
    field = GridField.uniform(diag_mixture([1.0], [1.0], [1.0], 0.2, 0.2), 1.0)
    obs = straight_walker(1.2, 0.0, start=(-1.9, 0.0))[None]  # now at (0.5, 0)
    base = rollout_hmp(field, obs, DT, 48, 1, HMPConfig(backend=backend))
    query = rollout_hmp(field, obs, DT, 48, 1, HMPConfig(outside_crop="query", backend=backend))
    assert bool(base.fallback[0, 0, 1:].all()) and not bool(query.fallback.any())
    assert base.heading_rad[0, 0, -1].item() < 0.3  # constant velocity from step 2 on
    assert query.heading_rad[0, 0, -1].item() == pytest.approx(1.0, abs=1e-3)


# --- stop-aware start -----------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_stop_aware_stander_on_a_still_map_stays_put(backend):
    still = uniform_field(diag_mixture([0.7, 0.3], [0.0, 0.05], [0.0, 2.0], 0.05, 1.0))
    obs = jittering_stander(20)
    cfg = HMPConfig(start="stop_aware", observed_speed="step_mean", backend=backend)
    r = rollout_hmp(still, obs, DT, 12, 3, cfg)
    np.testing.assert_array_equal(r.xy.numpy(), np.broadcast_to(obs[:, None, None, -1], r.xy.shape))
    assert bool((r.speed_mps == 0).all()) and not bool(r.fallback.any())
    paper = predict_trajectories(still, obs, DT, 12, 3, replace(cfg, start="paper"))
    assert np.linalg.norm(paper[:, 0, -1] - obs[:, -1], axis=-1).mean() > 0.3  # it drifts


@pytest.mark.parametrize("backend", BACKENDS)
def test_stop_aware_stander_in_a_strong_flow_starts_walking_along_each_mode(backend):
    flow = uniform_field(diag_mixture([0.6, 0.4], [1.2, 1.0], [0.5, 2.5], 0.2, 0.2))
    obs = jittering_stander(5)
    cfg = HMPConfig(start="stop_aware", backend=backend)
    r = rollout_hmp(flow, obs, DT, 12, 2, cfg)
    step1 = r.xy[:, :, 0].numpy() - obs[:, None, -1]  # (P, k, 2): the first step
    np.testing.assert_allclose(
        step1[:, 0], np.broadcast_to(DT * 1.2 * np.array([math.cos(0.5), math.sin(0.5)]), (5, 2))
    )
    np.testing.assert_allclose(
        step1[:, 1], np.broadcast_to(DT * 1.0 * np.array([math.cos(2.5), math.sin(2.5)]), (5, 2))
    )
    final = r.xy[:, :, -1].numpy() - obs[:, None, -1]
    heading = np.arctan2(final[..., 1], final[..., 0])
    np.testing.assert_allclose(heading[:, 0], 0.5, atol=0.02)
    np.testing.assert_allclose(heading[:, 1], 2.5, atol=0.02)
    assert np.linalg.norm(final, axis=-1).min() > 3.5


def test_stop_aware_start_changes_nothing_for_walkers_and_no_history():
    field = uniform_field(diag_mixture([0.7, 0.3], [0.0, 1.0], [0.0, 2.0], 0.05, 0.3))
    obs = np.stack([straight_walker(1.0, 0.3), straight_walker(0.6, 2.0, start=(2, 1))])
    single = obs[:1].copy()
    single[0, :-1] = np.nan  # one observed point: not known to stand
    for o in (obs, single):
        a = predict_trajectories(field, o, DT, 12, 3, HMPConfig())
        b = predict_trajectories(field, o, DT, 12, 3, HMPConfig(start="stop_aware"))
        np.testing.assert_array_equal(a, b)


def test_stop_aware_stander_outside_the_map_stays_put():
    obs = jittering_stander(3)
    pred = predict_trajectories(nowhere_field(), obs, DT, 12, 2, HMPConfig(start="stop_aware"))
    np.testing.assert_array_equal(pred, np.broadcast_to(obs[:, None, None, -1], pred.shape))


@pytest.mark.parametrize(
    ("field_name", "value", "match"),
    [
        ("start", "standing", "start"),
        ("observed_speed", "median", "observed_speed"),
        ("outside_crop", "zero", "outside_crop"),
        ("stop_speed_mps", -0.1, "stop_speed_mps"),
        ("start_walk_prob", 1.5, "start_walk_prob"),
    ],
)
def test_bad_option_values_are_errors_naming_the_field(field_name, value, match):
    field = uniform_field(diag_mixture([1.0], [1.0], [0.0]))
    cfg = replace(HMPConfig(), **{field_name: value})
    with pytest.raises(ValueError, match=match):
        rollout_hmp(field, straight_walker(1.0, 0.0)[None], DT, 4, 1, cfg)
