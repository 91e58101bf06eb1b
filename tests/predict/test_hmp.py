"""EgoNeMo-HMP (Algorithm 1) on hand-made fields, against hand-worked values and a scalar
re-implementation written from the paper's equations."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from egonemo.mixture import SWGMM
from egonemo.predict import GridField, HMPConfig, predict_trajectories, rollout_hmp
from egonemo.predict.baselines import constant_velocity
from egonemo.predict.hmp import reweighted_modes

from .helpers import DT, diag_mixture, straight_walker, uniform_field


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _normal(d: float, var: float) -> float:
    return math.exp(-0.5 * d * d / var) / math.sqrt(2 * math.pi * var)


def reference_hmp(obs, comps, dt, horizon, rank, cfg: HMPConfig):
    """Algorithm 1 for one rollout on a uniform field of diagonal components, scalar maths.

    ``comps``: (w, mean_speed, mean_heading, var_speed, var_heading) per component.
    """
    decay = math.exp(-dt / cfg.sigma_t_s)
    sums = [0.0, 0.0, 0.0, 0.0]
    for i in range(1, len(obs)):
        vx, vy = (obs[i][0] - obs[i - 1][0]) / dt, (obs[i][1] - obs[i - 1][1]) / dt
        w = decay ** (len(obs) - 1 - i)
        sums = [sums[0] + w, sums[1] + w * math.hypot(vx, vy), sums[2] + w * vx, sums[3] + w * vy]
    speed, heading = sums[1] / sums[0], math.atan2(sums[3], sums[2])
    theta_obs = heading
    vs, va = cfg.speed_std_mps**2, (cfg.heading_std_rate_rad_per_s * dt) ** 2
    x, y = obs[-1]
    mode = None
    out = []
    for _ in range(horizon):
        x, y = x + speed * math.cos(heading) * dt, y + speed * math.sin(heading) * dt
        post = []  # (weight, posterior speed, posterior heading, map speed, map heading)
        for w, ms, ma, var_s, var_a in comps:
            d_s, d_a = speed - ms, _wrap(heading - ma)
            post.append(
                (
                    w * _normal(d_s, var_s + vs) * _normal(d_a, var_a + va),
                    ms + var_s / (var_s + vs) * d_s,
                    ma + var_a / (var_a + va) * d_a,
                    ms,
                    ma,
                )
            )
        total = sum(p[0] for p in post)
        usable = [(p[0] / total, *p[1:]) for p in post if p[0] / total > cfg.w_th]
        if mode is None:
            usable.sort(key=lambda p: -p[0])
            chosen = usable[rank % len(usable)]
        else:
            chosen = min(
                usable,
                key=lambda p: (
                    (p[3] * math.cos(p[4]) - mode[0]) ** 2 + (p[3] * math.sin(p[4]) - mode[1]) ** 2
                ),
            )
        mode = (chosen[3] * math.cos(chosen[4]), chosen[3] * math.sin(chosen[4]))
        delta = _wrap(chosen[2] - theta_obs)
        heading = heading + math.exp(-cfg.beta * delta * delta) * delta
        speed = chosen[1]
        sums = [
            sums[0] * decay + 1,
            sums[1] * decay + speed,
            sums[2] * decay + speed * math.cos(heading),
            sums[3] * decay + speed * math.sin(heading),
        ]
        theta_obs = math.atan2(sums[3], sums[2])
        out.append((x, y))
    return np.array(out)


def test_first_two_steps_by_hand():
    phi, mu_s, var_s, var_a = 0.6, 1.3, 0.2**2, 0.3**2
    field = uniform_field(diag_mixture([1.0], [mu_s], [phi], 0.2, 0.3))
    obs = straight_walker(1.0, 0.0)[None]  # heading 0, 1 m/s, ends at (2, 0)
    pred = predict_trajectories(field, obs, dt_s=DT, horizon=2, k=1)

    # Step 1 moves with the observed velocity.
    assert pred[0, 0, 0] == pytest.approx([2.0 + DT, 0.0], abs=1e-12)
    # Posterior of the single component with N(v_0; (0.01 m/s)², (0.4 rad/s · Δt)²).
    vs, va = 0.01**2, (0.4 * DT) ** 2
    theta_m = phi + var_a / (var_a + va) * (0.0 - phi)  # = φ·va/(var_a + va)
    speed_m = mu_s + var_s / (var_s + vs) * (1.0 - mu_s)
    delta = theta_m - 0.0  # θ_obs = 0 exactly
    theta_1 = 0.0 + math.exp(-5.0 * delta**2) * delta
    expected = np.array([2.0 + DT, 0.0]) + DT * speed_m * np.array(
        [math.cos(theta_1), math.sin(theta_1)]
    )
    assert pred[0, 0, 1] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("rank", [0, 1], ids=["heavier-mode", "lighter-mode"])
def test_matches_scalar_reference_two_modes(rank):
    comps = [(0.55, 1.2, 0.35, 0.04, 0.09), (0.45, 0.9, 5.9, 0.03, 0.12)]
    mix = diag_mixture(
        [c[0] for c in comps],
        [c[1] for c in comps],
        [c[2] for c in comps],
    )
    # Replace the default stds with the per-component ones.
    mix = type(mix)(
        mix.weights,
        mix.mean_speed,
        mix.mean_heading,
        torch.tensor([[[c[3], 0.0], [0.0, c[4]]] for c in comps], dtype=torch.float64),
    )
    field = uniform_field(mix)
    walkers = [straight_walker(1.1, 0.1, start=(1.0, -2.0)), straight_walker(0.8, 6.1)]
    cfg = HMPConfig(anchor="appendix")  # the reference implements the literal equation
    pred = predict_trajectories(field, np.stack(walkers), dt_s=DT, horizon=24, k=2, config=cfg)
    for p, obs in enumerate(walkers):
        ref = reference_hmp(obs.tolist(), comps, DT, 24, rank, cfg)
        np.testing.assert_allclose(pred[p, rank], ref, atol=1e-9)


def test_two_modes_give_two_distinct_rollouts():
    field = uniform_field(diag_mixture([0.6, 0.4], [1.2, 1.2], [0.4, -0.4]))
    obs = straight_walker(1.2, 0.0)[None]
    pred = predict_trajectories(field, obs, dt_s=DT, horizon=12, k=2)
    assert pred[0, 0, -1, 1] > 0.3  # the heavier mode, left
    assert pred[0, 1, -1, 1] < -0.3  # the other mode, right
    assert np.linalg.norm(pred[0, 0, -1] - pred[0, 1, -1]) > 0.6
    # Matching reweighted means instead swaps the rollouts' modes (see the hmp docstring).
    swapped = predict_trajectories(
        field, obs, DT, 12, 2, HMPConfig(match_on="posterior", anchor="appendix")
    )
    assert swapped[0, 0, -1, 1] < 0.3


@pytest.mark.parametrize("anchor", ["appendix", "observed", "previous"])
def test_converges_to_a_sharp_uniform_flow(anchor):
    phi = 1.0
    field = uniform_field(diag_mixture([1.0], [1.0], [phi], 0.2, 0.05))
    obs = straight_walker(1.0, phi - 0.3)[None]
    r = rollout_hmp(field, obs, dt_s=DT, horizon=96, k=1, config=HMPConfig(anchor=anchor))
    assert r.heading_rad[0, 0, -1].item() == pytest.approx(phi, abs=0.01)


def test_appendix_anchor_overshoots_a_broad_mode():
    """Documented consequence: with θ_obs lagging, the literal update turns past the mode."""
    phi = math.pi / 2
    field = uniform_field(diag_mixture([1.0], [1.2], [phi], 0.2, 0.3))
    obs = straight_walker(1.0, 0.0)[None]
    heading = {
        a: rollout_hmp(field, obs, DT, 40, 1, HMPConfig(anchor=a)).heading_rad[0, 0].numpy()
        for a in ("appendix", "previous")
    }
    assert heading["appendix"].max() > phi + 0.5
    assert heading["previous"].max() < phi + 1e-6


def test_map_mode_velocity_settles_with_the_appendix_anchor():
    phi = 0.6
    field = uniform_field(diag_mixture([1.0], [1.2], [phi], 0.2, 0.3))
    obs = straight_walker(1.0, 0.0)[None]
    cfg = HMPConfig(mode_velocity="map", anchor="appendix")
    settled = rollout_hmp(field, obs, DT, 96, 1, cfg).heading_rad[0, 0].numpy()
    assert settled[-1] == pytest.approx(phi, abs=0.01)
    # A damped overshoot (spectral radius √a ≈ 0.89), no runaway.
    assert phi + 0.01 < settled.max() < 2 * phi


@pytest.mark.parametrize("anchor", ["observed", "previous"])
def test_straight_walker_on_agnostic_field_is_constant_velocity(anchor):
    # Heading std 30 rad: flat in heading; the posterior mode stays at the current velocity.
    field = uniform_field(diag_mixture([1.0], [1.0], [2.0], 5.0, 30.0))
    obs = np.stack([straight_walker(1.0, 0.7), straight_walker(1.4, 3.5, start=(3, 1))])
    hmp = predict_trajectories(field, obs, DT, 12, 3, HMPConfig(anchor=anchor))
    cvm = constant_velocity(None, obs, dt_s=DT, horizon=12, k=3)
    np.testing.assert_allclose(hmp, cvm, atol=2e-3)


def test_appendix_anchor_amplifies_a_small_turn_on_an_agnostic_field():
    """Documented consequence: with a flat map the linearised update has an eigenvalue 2a
    (a = exp(−Δt/σ_t) = 0.80), so a 2e-5 rad pull grows ~1.6x per step instead of dying out."""
    field = uniform_field(diag_mixture([1.0], [1.0], [2.0], 5.0, 30.0))
    obs = straight_walker(1.0, 0.7)[None]
    cfg = HMPConfig(anchor="appendix")
    heading = rollout_hmp(field, obs, DT, 24, 1, config=cfg).heading_rad[0, 0].numpy()
    drift = np.abs(heading - 0.7)
    assert drift[4] < 1e-3 and drift[-1] > 0.1
    assert drift[12] / drift[8] > 1.4**4


def test_field_that_contains_nothing_falls_back_to_constant_velocity():
    field = GridField.uniform(diag_mixture([1.0], [1.0], [2.0]), 1.0, centre_xy=(500.0, 500.0))
    obs = np.stack([straight_walker(1.0, 0.7), straight_walker(1.4, 3.5, start=(3, 1))])
    r = rollout_hmp(field, obs, dt_s=DT, horizon=12, k=2)
    np.testing.assert_allclose(r.xy.numpy(), constant_velocity(None, obs, DT, 12, 2), atol=1e-12)
    assert bool(r.fallback.all())


def test_fallback_stop_and_end():
    field = GridField.uniform(diag_mixture([1.0], [1.0], [2.0]), 1.0, centre_xy=(500.0, 500.0))
    obs = straight_walker(1.0, 0.7)[None]
    stop = predict_trajectories(field, obs, DT, 6, 1, HMPConfig(fallback="stop"))
    # The first step moves with v_0 (into no support); from there the walker stands still.
    np.testing.assert_allclose(stop[0, 0], np.repeat(stop[0, 0, :1], 6, 0))
    end = predict_trajectories(field, obs, DT, 6, 1, HMPConfig(fallback="end"))
    assert np.isfinite(end[0, 0, 0]).all() and np.isnan(end[0, 0, 1:]).all()


def test_fewer_modes_than_rollouts_repeat_the_top_mode_and_more_take_the_heaviest():
    obs = straight_walker(1.0, 0.0)[None]
    one = predict_trajectories(uniform_field(diag_mixture([1.0], [1.0], [0.3])), obs, DT, 8, 3)
    np.testing.assert_array_equal(one[0, 0], one[0, 2])
    # Ranked by weight after reweighting at the first step: evidence of a mode Δ rad from the
    # walker's heading is exp(−Δ²/(2(0.3² + (0.4Δt)²))), so 0.45·0.66 > 0.3·0.90 > 0.15·0.66,
    # and the mode opposite the walker (weight 0.1) is left out.
    four = uniform_field(diag_mixture([0.1, 0.45, 0.15, 0.3], [1.0] * 4, [3.0, 0.3, -0.3, 0.15]))
    r = predict_trajectories(four, obs, DT, 8, 3, HMPConfig(w_th=0.0))
    final_y = r[0, :, -1, 1]
    assert final_y[0] > final_y[1] > 0 > final_y[2]  # modes 0.3, 0.15 then -0.3 rad


def test_batched_equals_one_by_one():
    field = uniform_field(diag_mixture([0.5, 0.3, 0.2], [1.0, 1.3, 0.7], [0.2, 1.5, 4.0]))
    obs = np.stack([straight_walker(1.0, a, start=(a, -a)) for a in (0.0, 1.4, 3.9, 5.0)])
    obs[2, :3] = np.nan  # a shorter history
    together = predict_trajectories(field, obs, DT, 12, 3)
    for p in range(len(obs)):
        np.testing.assert_allclose(
            together[p], predict_trajectories(field, obs[p : p + 1], DT, 12, 3)[0]
        )


def test_types_and_errors():
    field = uniform_field(diag_mixture([1.0], [1.0], [0.0]))
    obs = straight_walker(1.0, 0.0)[None]
    assert isinstance(predict_trajectories(field, obs), np.ndarray)
    out = predict_trajectories(field, torch.as_tensor(obs), horizon=5, k=2)
    assert isinstance(out, torch.Tensor) and out.shape == (1, 2, 5, 2)
    bad = obs.copy()
    bad[0, -1] = np.nan
    with pytest.raises(ValueError, match="current position"):
        predict_trajectories(field, bad)
    with pytest.raises(ValueError, match=r"\(P, T_obs"):
        predict_trajectories(field, obs[0])


def test_horizon_and_k_accept_integral_floats_only():
    field = uniform_field(diag_mixture([1.0], [1.0], [0.0]))
    obs = straight_walker(1.0, 0.0)[None]
    np.testing.assert_array_equal(
        predict_trajectories(field, obs, horizon=12.0, k=2.0),  # type: ignore[arg-type]
        predict_trajectories(field, obs, horizon=12, k=2),
    )
    for bad in (12.5, -1, 0, math.nan, math.inf, "12", True):
        with pytest.raises(ValueError, match=rf"horizon must be a whole number >= 1, got {bad!r}"):
            predict_trajectories(field, obs, horizon=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="k must be a whole number"):
        rollout_hmp(field, obs, k=2.5)  # type: ignore[arg-type]


def test_reweighted_modes_equal_the_library_posterior():
    gen = torch.Generator().manual_seed(0)
    mix = SWGMM.from_raw(torch.randn(40, 4, 6, generator=gen, dtype=torch.float64))
    speed = torch.rand(40, generator=gen, dtype=torch.float64) * 2
    heading = torch.rand(40, generator=gen, dtype=torch.float64) * 2 * math.pi
    w, s, a = reweighted_modes(mix, speed, heading, 0.01**2, 0.133**2)
    post = mix.product_with_gaussian(speed, heading, 0.01**2, 0.133**2)
    torch.testing.assert_close(w, post.weights)
    torch.testing.assert_close(s, post.mean_speed)
    diff = torch.remainder(a - post.mean_heading + math.pi, 2 * math.pi) - math.pi
    torch.testing.assert_close(diff, torch.zeros_like(diff), atol=1e-9, rtol=0)


def test_nan_map_output_falls_back_instead_of_poisoning_the_rollout():
    raw = torch.full((1, 1, 2, 6), math.nan, dtype=torch.float64)
    field = GridField(SWGMM.from_raw(raw), (-50.0, -50.0), 100.0)
    obs = straight_walker(1.0, 0.7)[None]
    r = rollout_hmp(field, obs, DT, 6, 2)
    np.testing.assert_allclose(r.xy.numpy(), constant_velocity(None, obs, DT, 6, 2), atol=1e-12)
    assert bool(r.fallback.all())


@pytest.mark.parametrize(
    "cfg",
    [
        HMPConfig(),
        HMPConfig(anchor="observed", speed_source="observed"),
        HMPConfig(anchor="previous", match_on="posterior", fallback="stop"),
        HMPConfig(fallback="end", w_th=0.2, no_history_speed_mps=0.5),
        HMPConfig(mode_velocity="map"),
        HMPConfig(mode_velocity="map", match_on="posterior", anchor="appendix"),
        HMPConfig(observed_speed="mean_vector", speed_source="observed"),
        HMPConfig(outside_crop="query", fallback="end"),
        HMPConfig(start="stop_aware", stop_speed_mps=0.6, start_walk_prob=0.3),
    ],
    ids=[
        "defaults",
        "observed",
        "previous-posterior-stop",
        "end",
        "map-velocity",
        "map-velocity-posterior-appendix",
        "mean-vector-speed",
        "query-outside",
        "stop-aware",
    ],
)
def test_numba_and_torch_backends_agree(cfg):
    """The compiled CPU step and the torch step are the same algorithm."""
    gen = torch.Generator().manual_seed(1)
    raw = torch.randn(8, 8, 3, 6, generator=gen, dtype=torch.float64)
    raw[2, 3] = math.nan  # one broken cell
    field = GridField(SWGMM.from_raw(raw), (-4.0, -4.0), 1.0)  # walkers leave it
    rng = np.random.default_rng(2)
    obs = np.cumsum(rng.normal(0.0, 0.3, (9, 5, 2)), axis=1) - 1.0
    obs[0, :-1] = np.nan  # no history
    obs[1, :2] = np.nan
    out = {
        backend: rollout_hmp(field, obs, DT, 20, 3, replace(cfg, backend=backend))
        for backend in ("numba", "torch")
    }
    for a, b in zip(out["numba"], out["torch"], strict=True):
        torch.testing.assert_close(a, b, equal_nan=True, rtol=1e-9, atol=1e-9)
    assert bool(out["numba"].fallback.any()) and not bool(out["numba"].fallback.all())
