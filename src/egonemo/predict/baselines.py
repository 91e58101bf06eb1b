"""Baselines with the call shape of :func:`~egonemo.predict.predict_trajectories`.

**Constant velocity** (:func:`constant_velocity`): the observed velocity (exponential kernel,
as EgoNeMo-HMP's ``getObservedVelocity``) held for the whole horizon; the field is ignored and
the ``k`` rollouts are identical.

**CLiFF-LHMP** (:func:`cliff_lhmp`, Zhu et al. 2023, as its public ``trajectory_predictor.py``
does it; see ``reference/mod-anchors.md`` §4). The current speed and heading are the
half-Gaussian-weighted mean of the observed ones (σ = 1.5 samples, heaviest on the newest).
Then, each step of Δt, from the current position x:

1. query the map at x; where it has no support, the reference stops the rollout;
2. sample a component by weight and a (speed, heading) from its unwrapped normal, heading
   wrapped to [0, 2π); the sampled speed is discarded, the observed speed kept;
3. blend: λ = exp(−β Δθ²), Δθ = |wrap(θ_s − θ)|, and θ ← the circular mean of [θ_s, θ] with
   weights [λ, 1 − λ];
4. move: x ← x + ρ (cos θ, sin θ) Δt.

Differences from the reference, on purpose: the support test is the field's ``contains``
(for a CLiFF-map CSV, ``load_cliff_map(radius_m=…)``; the reference compares a *squared*
distance with r, so its r = 0.5 is a 0.707 m radius, and among the locations in range it takes
the one with the largest observation ratio, a choice that belongs to the CLiFF field here);
where the field has no support the default is to continue at constant velocity so every
method is scored on the same steps (``fallback="end"`` stops as the reference does);
observed headings come from position differences, weighted by step length (see
:mod:`egonemo.predict.observed`). Sampling draws the component and two normals exactly as
:meth:`SWGMM.sample` does, so the random stream is the library's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import overload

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
    step_count,
    to_output,
)
from egonemo.predict.observed import Kernel, observed_velocity


@dataclass(frozen=True)
class CVMConfig:
    """Parameters of the constant-velocity model."""

    sigma_t_s: float = 1.5
    """Kernel time scale of the observed velocity (exponential kernel), seconds."""
    no_history_speed_mps: float = 0.0
    """Speed of a pedestrian with fewer than two finite observed positions."""


@dataclass(frozen=True)
class CliffLHMPConfig:
    """Parameters of the stochastic CLiFF-LHMP baseline (reference defaults)."""

    beta: float = 1.0
    """Blend parameter β, rad⁻²: λ = exp(−β Δθ²) (the reference uses 1 on ATC and THÖR)."""
    observed_kernel: Kernel = "gaussian"
    """Kernel of the observed velocity: the reference's half-Gaussian over samples, or the
    exponential kernel of EgoNeMo-HMP."""
    sigma_steps: float = 1.5
    """σ of the half-Gaussian kernel, in samples."""
    sigma_t_s: float = 1.5
    """Time scale of the exponential kernel, seconds (when ``observed_kernel`` is exponential)."""
    fallback: Fallback = "constant_velocity"
    """Where the field has no support: constant_velocity, stop, or end (the reference)."""
    no_history_speed_mps: float = 0.0
    """Speed of a pedestrian with fewer than two finite observed positions."""
    seed: int = 0
    """Seed of the sampling generator when no generator is passed."""


def constant_velocity_rollouts(
    field: MoDField | None,
    observed_xy: npt.ArrayLike | Tensor,
    dt_s: float = 0.333,
    horizon: int = 12,
    k: int = 3,
    config: CVMConfig | None = None,
) -> Rollouts:
    """The constant-velocity model's full record; ``field`` is ignored (may be None)."""
    cfg = config or CVMConfig()
    horizon, k = step_count("horizon", horizon), step_count("k", k)
    check_common(dt_s, horizon, k, "constant_velocity")
    obs = as_observed(observed_xy)
    v = observed_velocity(
        obs, dt_s, time_scale_s=cfg.sigma_t_s, no_history_speed_mps=cfg.no_history_speed_mps
    )
    step = dt_s * torch.stack(
        [v.speed_mps * torch.cos(v.heading_rad), v.speed_mps * torch.sin(v.heading_rad)], -1
    )  # (P, 2)
    n = torch.arange(1, horizon + 1, dtype=obs.dtype, device=obs.device)
    xy = obs[:, -1, None, :] + n[None, :, None] * step[:, None, :]  # (P, H, 2)
    num_ped = obs.shape[0]
    return Rollouts(
        xy[:, None].expand(num_ped, k, horizon, 2).clone(),
        v.speed_mps[:, None, None].expand(num_ped, k, horizon).clone(),
        v.heading_rad[:, None, None].expand(num_ped, k, horizon).clone(),
        torch.zeros(num_ped, k, horizon, dtype=torch.bool, device=obs.device),
    )


def cliff_lhmp_rollouts(
    field: MoDField,
    observed_xy: npt.ArrayLike | Tensor,
    dt_s: float = 0.333,
    horizon: int = 12,
    k: int = 20,
    config: CliffLHMPConfig | None = None,
    generator: torch.Generator | None = None,
) -> Rollouts:
    """CLiFF-LHMP's full record: ``k`` sampled rollouts per pedestrian (module docstring)."""
    cfg = config or CliffLHMPConfig()
    horizon, k = step_count("horizon", horizon), step_count("k", k)
    check_common(dt_s, horizon, k, cfg.fallback)
    obs = as_observed(observed_xy)
    gen = generator or torch.Generator(device=obs.device).manual_seed(cfg.seed)
    num_ped = obs.shape[0]
    num_roll = num_ped * k
    v = observed_velocity(
        obs,
        dt_s,
        kernel=cfg.observed_kernel,
        time_scale_s=cfg.sigma_t_s,
        sigma_steps=cfg.sigma_steps,
        no_history_speed_mps=cfg.no_history_speed_mps,
    )
    pos = obs[:, -1].repeat_interleave(k, 0)  # (B, 2), rollout b = p·k + j
    speed = v.speed_mps.repeat_interleave(k)
    heading = v.heading_rad.repeat_interleave(k)
    obs_speed = speed

    out_xy = torch.empty(num_roll, horizon, 2, dtype=obs.dtype, device=obs.device)
    out_speed = torch.empty(num_roll, horizon, dtype=obs.dtype, device=obs.device)
    out_heading = torch.empty_like(out_speed)
    out_fallback = torch.empty(num_roll, horizon, dtype=torch.bool, device=obs.device)
    for t in range(horizon):
        mix = field.query(pos)
        weights = mix.weights.to(obs.dtype)  # (B, K)
        total = weights.sum(-1)
        usable = field_support(field, pos) & (total > 0) & torch.isfinite(total)
        # Rows without components get uniform weights so the draw is defined; they fall back.
        safe = torch.where(usable[:, None], weights, torch.ones_like(weights))
        comp = torch.multinomial(safe, 1, replacement=True, generator=gen)  # (B, 1)
        noise = torch.randn((2, 1, num_roll), generator=gen, dtype=mix.dtype, device=obs.device)
        mu_a = mix.mean_heading.gather(1, comp)[:, 0].to(obs.dtype)
        std_a = mix.std_heading.gather(1, comp)[:, 0].to(obs.dtype)
        rho = mix.rho.gather(1, comp)[:, 0].to(obs.dtype)
        n0, n1 = noise[0, 0].to(obs.dtype), noise[1, 0].to(obs.dtype)
        sampled = mu_a + std_a * (rho * n0 + torch.sqrt((1 - rho) * (1 + rho)) * n1)
        lam = torch.exp(-cfg.beta * wrap_residual(sampled - heading) ** 2)
        # The weighted circular mean of [θ_s, θ] is the angle of λ·e^{iθ_s} + (1 − λ)·e^{iθ}.
        blended = torch.angle(torch.polar(lam, sampled) + torch.polar(1 - lam, heading))
        heading = torch.where(usable, blended, heading)
        if cfg.fallback == "stop":
            speed = torch.where(usable, obs_speed, torch.zeros_like(speed))
        pos = pos + dt_s * torch.view_as_real(torch.polar(speed, heading))
        out_xy[:, t] = pos
        out_speed[:, t] = speed
        out_heading[:, t] = wrap_heading(heading)
        out_fallback[:, t] = ~usable

    if cfg.fallback == "end":
        # The reference stops at a position without map: no further positions are predicted.
        gone = torch.cumsum(out_fallback.long(), dim=1) > 0
        out_xy = torch.where(gone[..., None], math.nan, out_xy)
    return Rollouts(
        out_xy.reshape(num_ped, k, horizon, 2),
        out_speed.reshape(num_ped, k, horizon),
        out_heading.reshape(num_ped, k, horizon),
        out_fallback.reshape(num_ped, k, horizon),
    )


@overload
def constant_velocity(
    field: MoDField | None,
    observed_xy: Tensor,
    dt_s: float = ...,
    horizon: int = ...,
    k: int = ...,
    config: CVMConfig | None = ...,
) -> Tensor: ...
@overload
def constant_velocity(
    field: MoDField | None,
    observed_xy: npt.ArrayLike,
    dt_s: float = ...,
    horizon: int = ...,
    k: int = ...,
    config: CVMConfig | None = ...,
) -> np.ndarray: ...
def constant_velocity(
    field: MoDField | None,
    observed_xy: npt.ArrayLike | Tensor,
    dt_s: float = 0.333,
    horizon: int = 12,
    k: int = 3,
    config: CVMConfig | None = None,
) -> np.ndarray | Tensor:
    """Constant-velocity futures ``(P, k, H, 2)`` of histories ``(P, T_obs, 2)``."""
    with torch.inference_mode():
        result = constant_velocity_rollouts(field, observed_xy, dt_s, horizon, k, config).xy
    return to_output(result, observed_xy)


@overload
def cliff_lhmp(
    field: MoDField,
    observed_xy: Tensor,
    dt_s: float = ...,
    horizon: int = ...,
    k: int = ...,
    config: CliffLHMPConfig | None = ...,
    generator: torch.Generator | None = ...,
) -> Tensor: ...
@overload
def cliff_lhmp(
    field: MoDField,
    observed_xy: npt.ArrayLike,
    dt_s: float = ...,
    horizon: int = ...,
    k: int = ...,
    config: CliffLHMPConfig | None = ...,
    generator: torch.Generator | None = ...,
) -> np.ndarray: ...
def cliff_lhmp(
    field: MoDField,
    observed_xy: npt.ArrayLike | Tensor,
    dt_s: float = 0.333,
    horizon: int = 12,
    k: int = 20,
    config: CliffLHMPConfig | None = None,
    generator: torch.Generator | None = None,
) -> np.ndarray | Tensor:
    """CLiFF-LHMP futures ``(P, k, H, 2)``: ``k`` sampled rollouts per pedestrian.

    Randomness comes only from ``generator`` (default: a new one seeded with ``config.seed``),
    so the same seed gives the same output.
    """
    with torch.inference_mode():
        result = cliff_lhmp_rollouts(field, observed_xy, dt_s, horizon, k, config, generator).xy
    return to_output(result, observed_xy)
