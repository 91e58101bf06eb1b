"""Deterministic EgoNeMo-HMP (the paper's Algorithm 1 and appendix A) on any MoDField.

From the observed history of each pedestrian, ``k`` deterministic rollouts are made, one per
mode of the map at the first step. All P·k rollouts advance together, one vectorised step at a
time (one ``field.query`` of all P·k positions per step; the only Python loop is over the H
steps). For step t = 1..H:

1. ``getNewPosition``: ``x_t = x_{t−1} + v_{t−1} Δt``.
2. ``f_motion``: ``p_M = field.query(x_t)``, the SWGMM at the new position.
3. ``reweightDistribution``: ``p_M ← p_M · N((ρ, θ); v_{t−1}, diag(σ_ρ², σ_θ²))``, the
   closed-form posterior of :meth:`SWGMM.product_with_gaussian` (K kept, each posterior
   component continues its prior one, weights rescaled by each component's evidence).
4. ``getVelocityMode``: among the posterior components whose weight exceeds ``w_th``, the one
   closest (Euclidean distance of velocity vectors, m/s) to the previous mode; its posterior
   mean is ``v_{M,t}``. At a rollout's first usable step, rollout j takes the j-th heaviest
   component above ``w_th`` instead (see "Mode assignment").
5. ``predictVelocity``: ``θ_t = θ_{t−1} + κ(Δ)·Δ`` with ``Δ = wrap(θ_{M,t} − θ_obs)`` and
   ``κ(Δ) = exp(−β Δ²)``; the speed comes from the mode (default) or the observation.
6. ``getObservedVelocity``: ``v_obs`` re-estimated over ``T_obs ∪ T_fut`` (exponential kernel
   with σ_t; see :mod:`egonemo.predict.observed`).

Decisions where the paper leaves room (each a field of :class:`HMPConfig`):

- **Δt scaling of the transition Gaussian.** The parameter table gives σ_ρ² = (0.01 m/s)² and
  σ_θ² = (0.4 rad/s)². σ_ρ is a speed, so it is used as is. σ_θ is an angular *rate*: the
  heading change allowed over one step is σ_θ·Δt (0.133 rad at Δt = 0.333 s), the only reading
  that makes the units an angle. (A random-walk reading, σ_θ·√Δt, would need rad/√s.)
- **Speed.** ``speed_source="mode"`` (default): ρ_t is the speed of the selected posterior
  mode. The appendix says the method "directly utilises the mode velocity", and σ_ρ only
  matters if the posterior's speed is used; with σ_ρ = 0.01 m/s that speed moves towards the
  map's by a fraction σ_ρ²/(σ_ρ² + σ²_speed) per step, i.e. it stays close to the current speed
  and drifts slowly to the map's. ``"observed"`` keeps the observed speed (CLiFF-LHMP's rule).
- **Anchoring** (``anchor="appendix"``, the default: appendix A's equation exactly,
  ``θ_t = θ_{t−1} + κ(Δ)Δ`` with ``Δ = wrap(θ_{M,t} − θ_obs)``). The increment is measured
  from ``θ_obs`` but added to ``θ_{t−1}``, and ``θ_{M,t}`` is the *reweighted* mode, which sits
  a fraction ``1 − g`` of the way from the map's mode back at ``θ_{t−1}``
  (``g = σ_θ²Δt² / (σ²_heading + σ_θ²Δt²)``). Linearised (κ ≈ 1, ``a = exp(−Δt/σ_t)``), the
  error to a uniform flow evolves with a 2×2 matrix of determinant ``(2 − g)·a``: the update
  is stable only where ``g > 2 − 1/a`` (0.75 at the paper's Δt and σ_t, i.e. map heading stds
  below ≈ 0.077 rad). On broad modes it overshoots and can turn full circles before κ damps
  it; on a flat (agnostic) map a tiny pull grows ≈ 1.6× per step. Both are pinned by tests.
  ``anchor="observed"`` (``θ_t = θ_obs + κ(Δ)Δ``: base and difference at θ_obs) is stable,
  converging at rate ``1 − g``; ``anchor="previous"`` is CLiFF-style blending from θ_{t−1}.
- **Which mode is "closest".** ``match_on="prior"`` (default) compares the *map's*
  component means (before reweighting) with the map mean of the mode followed at t−1. The
  posterior means all move with the current velocity (the transition Gaussian is much tighter
  than the map's components), so comparing posterior means with the previous posterior mode
  makes a rollout jump to whichever component now sits near where its own mode was one step
  ago: on a two-way split at ±0.4 rad both rollouts swap sides after two steps
  (``tests/predict/test_hmp.py::test_two_modes_give_two_distinct_rollouts`` fails with
  ``match_on="posterior"``). Comparing map modes keeps the identity the paper asks for
  ("temporal consistency") and still follows a mode that bends across the map.
- **No usable mode** (outside ``field.contains`` or no component above ``w_th``):
  ``fallback="constant_velocity"`` (default) keeps ``v_{t−1}``; ``"stop"`` stands still;
  ``"end"`` ends the rollout (NaN positions from there on). The previous mode is kept, so a
  rollout that re-enters the map continues with the closest mode to it.
- **Mode assignment.** Components above ``w_th`` at the first usable step are ranked by
  posterior weight; rollout j takes rank ``j mod n`` (n of them). So with K > k the k heaviest
  start rollouts; with n < k the ranks repeat (n = 1: all rollouts follow the top mode and are
  identical), which keeps the output shape fixed and never invents a mode.
- **No observed velocity** (T_obs = 1 or a single finite position): speed
  ``no_history_speed_mps`` (0: the person stays put unless the mode's speed takes over) and
  heading 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, overload

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from egonemo.field import MoDField
from egonemo.mixture import wrap_heading, wrap_residual
from egonemo.predict._rollout import (
    Fallback,
    Rollouts,
    as_observed,
    check_common,
    field_support,
    to_output,
)
from egonemo.predict.observed import VelocityAverage


@dataclass(frozen=True)
class HMPConfig:
    """Parameters of the deterministic EgoNeMo-HMP (paper, appendix A, Table 4).

    The step ``dt_s``, the horizon and ``k`` are arguments of :func:`predict_trajectories`.
    """

    sigma_t_s: float = 1.5
    """Kernel time scale σ_t of ``getObservedVelocity``, seconds: weight exp(−age/σ_t)."""
    w_th: float = 0.05
    """Mode weight threshold: posterior components with weight ≤ w_th are never followed."""
    beta: float = 5.0
    """Velocity blend parameter β, rad⁻²: the heading kernel is exp(−β Δθ²)."""
    speed_std_mps: float = 0.01
    """σ_ρ of the transition Gaussian centred at the current velocity, m/s (used as is)."""
    heading_std_rate_rad_per_s: float = 0.4
    """σ_θ of the transition Gaussian, rad/s; the per-step heading std is σ_θ·Δt."""
    speed_source: Literal["mode", "observed"] = "mode"
    """Speed of the next step: the selected posterior mode's, or the observed (kept) speed."""
    anchor: Literal["appendix", "observed", "previous"] = "appendix"
    """Heading update, with Δ = wrap(θ_M − ref): ``appendix`` θ_{t−1} + κ(Δ)Δ with ref θ_obs
    (the paper's equation, exactly); ``observed`` θ_obs + κ(Δ)Δ with ref θ_obs; ``previous``
    θ_{t−1} + κ(Δ)Δ with ref θ_{t−1} (CLiFF-style). See the module docstring on stability."""
    match_on: Literal["prior", "posterior"] = "prior"
    """Which means ``getVelocityMode`` compares with the previous mode: the map's component
    means (stable identity) or the reweighted ones (which all follow the current velocity)."""
    fallback: Fallback = "constant_velocity"
    """Where the map gives no usable mode: constant_velocity, stop or end (NaN from there)."""
    no_history_speed_mps: float = 0.0
    """Observed speed of a pedestrian with fewer than two finite observed positions."""


def rollout_hmp(
    field: MoDField,
    observed_xy: npt.ArrayLike | Tensor,
    dt_s: float = 0.333,
    horizon: int = 12,
    k: int = 3,
    config: HMPConfig | None = None,
) -> Rollouts:
    """Algorithm 1 for NaN-padded histories ``(P, T_obs, 2)``; the full record of the rollouts.

    See the module docstring for the steps and the decisions; :func:`predict_trajectories` is
    the same returning positions only.
    """
    cfg = config or HMPConfig()
    check_common(dt_s, horizon, k, cfg.fallback)
    obs = as_observed(observed_xy)
    num_ped = obs.shape[0]
    num_roll = num_ped * k
    device, dtype = obs.device, obs.dtype
    speed_var = cfg.speed_std_mps**2
    heading_var = (cfg.heading_std_rate_rad_per_s * dt_s) ** 2

    avg = VelocityAverage.from_history(obs, dt_s, cfg.sigma_t_s).repeat_interleave(k)
    v_obs = avg.estimate(cfg.no_history_speed_mps)
    pos = obs[:, -1].repeat_interleave(k, 0)  # (B, 2), rollout b = p·k + j
    speed, heading = v_obs.speed_mps, v_obs.heading_rad  # v_{t−1}, (B,)
    mode_vx = torch.zeros(num_roll, dtype=dtype, device=device)  # v_{M,t−1} as a vector
    mode_vy = torch.zeros_like(mode_vx)
    assigned = torch.zeros(num_roll, dtype=torch.bool, device=device)
    rank = torch.arange(k, device=device).repeat(num_ped)  # j of each rollout

    out_xy = torch.empty(num_roll, horizon, 2, dtype=dtype, device=device)
    out_speed = torch.empty(num_roll, horizon, dtype=dtype, device=device)
    out_heading = torch.empty_like(out_speed)
    out_fallback = torch.empty(num_roll, horizon, dtype=torch.bool, device=device)

    for t in range(horizon):
        pos = pos + dt_s * torch.stack([speed * torch.cos(heading), speed * torch.sin(heading)], -1)
        prior = field.query(pos)
        post = prior.product_with_gaussian(speed, heading, speed_var, heading_var)
        weights = post.weights.to(dtype)  # (B, K)
        comp_speed = post.mean_speed.to(dtype)
        comp_heading = post.mean_heading.to(dtype)
        usable = (weights > cfg.w_th) & torch.isfinite(comp_speed) & torch.isfinite(comp_heading)
        usable &= field_support(field, pos)[:, None]
        num_usable = usable.sum(-1)  # (B,)
        has_mode = num_usable > 0

        # First usable step: rollout j takes the (j mod n)-th heaviest usable component.
        by_weight = torch.argsort(torch.where(usable, weights, -1.0), dim=-1, descending=True)
        first = by_weight.gather(1, (rank % num_usable.clamp(min=1))[:, None])[:, 0]
        # Later steps: the usable component closest to the previous mode, in velocity space.
        match = prior if cfg.match_on == "prior" else post
        match_speed, match_heading = match.mean_speed.to(dtype), match.mean_heading.to(dtype)
        comp_vx = match_speed * torch.cos(match_heading)
        comp_vy = match_speed * torch.sin(match_heading)
        dist2 = (comp_vx - mode_vx[:, None]) ** 2 + (comp_vy - mode_vy[:, None]) ** 2
        closest = torch.where(usable, dist2, torch.inf).argmin(-1)
        chosen = torch.where(assigned, closest, first)[:, None]
        m_speed = comp_speed.gather(1, chosen)[:, 0].clamp(min=0.0)
        m_heading = comp_heading.gather(1, chosen)[:, 0]

        theta_ref = heading if cfg.anchor == "previous" else v_obs.heading_rad
        theta_base = v_obs.heading_rad if cfg.anchor == "observed" else heading
        delta = wrap_residual(m_heading - theta_ref)
        new_heading = wrap_heading(theta_base + torch.exp(-cfg.beta * delta * delta) * delta)
        new_speed = m_speed if cfg.speed_source == "mode" else v_obs.speed_mps

        fb_speed = torch.zeros_like(speed) if cfg.fallback == "stop" else speed
        speed = torch.where(has_mode, new_speed, fb_speed)
        heading = torch.where(has_mode, new_heading, heading)
        mode_vx = torch.where(has_mode, comp_vx.gather(1, chosen)[:, 0], mode_vx)
        mode_vy = torch.where(has_mode, comp_vy.gather(1, chosen)[:, 0], mode_vy)
        assigned |= has_mode
        avg = avg.push(speed, heading)
        v_obs = avg.estimate(cfg.no_history_speed_mps)

        out_xy[:, t] = pos
        out_speed[:, t] = speed
        out_heading[:, t] = heading
        out_fallback[:, t] = ~has_mode

    if cfg.fallback == "end":
        # A rollout ends at its first step without a mode: that position is still its last.
        gone = torch.cumsum(out_fallback.long(), dim=1) > 0
        gone = torch.cat([torch.zeros_like(gone[:, :1]), gone[:, :-1]], dim=1)
        out_xy = torch.where(gone[..., None], torch.nan, out_xy)
    return Rollouts(
        out_xy.reshape(num_ped, k, horizon, 2),
        out_speed.reshape(num_ped, k, horizon),
        out_heading.reshape(num_ped, k, horizon),
        out_fallback.reshape(num_ped, k, horizon),
    )


@overload
def predict_trajectories(
    field: MoDField,
    observed_xy: Tensor,
    dt_s: float = ...,
    horizon: int = ...,
    k: int = ...,
    config: HMPConfig | None = ...,
) -> Tensor: ...
@overload
def predict_trajectories(
    field: MoDField,
    observed_xy: npt.ArrayLike,
    dt_s: float = ...,
    horizon: int = ...,
    k: int = ...,
    config: HMPConfig | None = ...,
) -> np.ndarray: ...
def predict_trajectories(
    field: MoDField,
    observed_xy: npt.ArrayLike | Tensor,
    dt_s: float = 0.333,
    horizon: int = 12,
    k: int = 3,
    config: HMPConfig | None = None,
) -> np.ndarray | Tensor:
    """Deterministic EgoNeMo-HMP: ``k`` rollouts per pedestrian, one from each map mode.

    Args:
        field: any MoDField (EgoNeMo's estimate, a CLiFF-map, a :class:`GridField`), in the
            frame of ``observed_xy``.
        observed_xy: ``(P, T_obs, 2)`` observed positions every ``dt_s``, oldest first; the
            last is the current position and must be finite, missing leading steps are NaN.
        dt_s: the time step of the history and of the prediction, seconds.
        horizon: H, the number of predicted steps.
        k: rollouts per pedestrian.
        config: the algorithm's parameters (defaults: the paper's Table 4).

    Returns:
        ``(P, k, H, 2)`` predicted positions at steps 1..H; a tensor for a tensor input,
        else a float64 numpy array. Rollout 0 starts from the heaviest mode.
    """
    with torch.inference_mode():
        result = rollout_hmp(field, observed_xy, dt_s, horizon, k, config).xy
    return to_output(result, observed_xy)
