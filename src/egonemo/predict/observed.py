"""The observed velocity of a pedestrian: a kernel-weighted average over its past steps.

``getObservedVelocity`` of the paper's Algorithm 1 (appendix A): per-step velocities are the
finite differences of consecutive positions, ``(x_i − x_{i−1}) / Δt``; the current velocity is
their weighted average with weight ``exp(−age_s / σ_t)``, where ``age_s`` is how long ago the
step ended (the newest step has age 0 and weight 1, each older one ``exp(−Δt/σ_t)`` times
less; σ_t = 1.5 s). CLiFF-LHMP instead uses a half-Gaussian over the step index,
``exp(−age_steps² / (2σ²))`` with σ = 1.5 samples; both kernels are here.

How speed and heading are averaged:

- speed, ``speed_estimate="step_mean"`` (the paper's reading, the default): the weighted mean
  of the step speeds ``|v_i|``, so a turning walker does not slow down the way the length of
  the mean vector would. It does not cancel position noise: every step of a standing person
  has a positive length, so 3 cm of noise at 3 fps reads as ~0.16 m/s (0.6 m of drift over
  12 predicted steps);
- speed, ``speed_estimate="mean_vector"``: the length of the weighted mean velocity vector,
  ``|Σ w_i v_i| / Σ w_i`` (the weighted mean displacement per second). Noise cancels between
  steps (the same standing person reads ~0.03 m/s); a walker turning by a total angle φ over
  the history reads slower by about the factor ``sin(φ/2)/(φ/2)`` (1 % at 0.5 rad);
- heading is the direction of the weighted mean velocity *vector*, i.e. the circular mean of
  the step headings weighted by kernel × step length. A step of zero length has no direction,
  so it must carry no heading weight (a unit-vector circular mean would count it as 0 rad).

Missing steps: a history may be NaN-padded at the start (a track seen for fewer than
``T_obs`` frames). A step counts only when both of its positions are finite; a pedestrian with
no such step (``T_obs = 1`` or a single finite position) has no observed velocity, and gets
``no_history_speed_mps`` (default 0: it stands still) with heading 0 and ``has_velocity`` False.

The exponential kernel has a recursive form: pushing a new step multiplies every old weight by
``exp(−Δt/σ_t)`` and adds the new one with weight 1. :class:`VelocityAverage` keeps the
running sums (Σw, Σwρ, Σw v), so Algorithm 1 re-estimates ``v_obs`` from
``T_obs ∪ T_fut`` after every predicted step in O(1) instead of re-weighting the history.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import torch
from torch import Tensor

from egonemo.mixture import wrap_heading

Kernel = Literal["exponential", "gaussian"]
SpeedEstimate = Literal["step_mean", "mean_vector"]
"""How the observed speed is taken from the steps (see the module docstring)."""
SPEED_ESTIMATES: tuple[str, ...] = ("step_mean", "mean_vector")


def check_speed_estimate(speed_estimate: str) -> None:
    if speed_estimate not in SPEED_ESTIMATES:
        raise ValueError(f"speed_estimate must be one of {SPEED_ESTIMATES}, got {speed_estimate!r}")


class ObservedVelocity(NamedTuple):
    """A velocity estimate per pedestrian, each ``(P,)``."""

    speed_mps: Tensor
    heading_rad: Tensor
    """In [0, 2π); 0 where ``has_velocity`` is False."""
    has_velocity: Tensor
    """Bool: at least one finite step was observed."""


def step_velocities(observed_xy: Tensor, dt_s: float) -> tuple[Tensor, Tensor, Tensor]:
    """Finite-difference velocities of ``(P, T, 2)`` histories.

    Returns ``vx_mps``, ``vy_mps`` ``(P, T−1)`` (0 where missing) and ``valid`` ``(P, T−1)``,
    True where both positions of the step are finite.
    """
    diff = (observed_xy[:, 1:] - observed_xy[:, :-1]) / dt_s  # (P, T-1, 2)
    valid = torch.isfinite(diff).all(-1)
    diff = torch.where(valid[..., None], diff, torch.zeros_like(diff))
    return diff[..., 0], diff[..., 1], valid


def kernel_weights(
    num_steps: int,
    dt_s: float,
    kernel: Kernel = "exponential",
    time_scale_s: float = 1.5,
    sigma_steps: float = 1.5,
    *,
    dtype: torch.dtype = torch.float64,
    device: torch.device | None = None,
) -> Tensor:
    """Weights ``(num_steps,)`` of steps ordered oldest to newest (the newest has weight 1).

    ``exponential``: ``exp(−age_s / time_scale_s)`` with ``age_s = age_steps · dt_s``;
    ``gaussian``: ``exp(−age_steps² / (2 sigma_steps²))`` (CLiFF-LHMP).
    """
    age_steps = torch.arange(num_steps - 1, -1, -1, dtype=dtype, device=device)
    if kernel == "exponential":
        return torch.exp(-age_steps * dt_s / time_scale_s)
    if kernel == "gaussian":
        return torch.exp(-0.5 * (age_steps / sigma_steps) ** 2)
    raise ValueError(f"kernel must be 'exponential' or 'gaussian', got {kernel!r}")


class VelocityAverage(NamedTuple):
    """Running sums of the exponentially weighted velocity average over ``B`` histories.

    Immutable: :meth:`push` returns a new average. Σw, Σw·ρ and Σw·v are kept apart (not
    stacked) because the predictor pushes once per step and each op costs microseconds.
    """

    weight: Tensor
    """(B,) Σw."""
    speed_sum: Tensor
    """(B,) Σw·ρ, m/s."""
    velocity_sum: Tensor
    """(B, 2) Σw·(v_x, v_y), m/s."""
    decay: float
    """``exp(−Δt/σ_t)``: the factor every old weight is multiplied by per step."""

    @classmethod
    def from_history(
        cls, observed_xy: Tensor, dt_s: float, time_scale_s: float = 1.5
    ) -> VelocityAverage:
        """The average over NaN-padded histories ``(P, T, 2)``, exponential kernel."""
        vx, vy, valid = step_velocities(observed_xy, dt_s)
        w = kernel_weights(
            vx.shape[1], dt_s, "exponential", time_scale_s, dtype=vx.dtype, device=vx.device
        )
        w = w * valid  # (P, T-1)
        velocity = torch.stack([(w * vx).sum(1), (w * vy).sum(1)], -1)
        speed = (w * torch.hypot(vx, vy)).sum(1)
        return cls(w.sum(1), speed, velocity, math.exp(-dt_s / time_scale_s))

    def repeat_interleave(self, repeats: int) -> VelocityAverage:
        """Each row repeated ``repeats`` times in place (pedestrians → rollouts)."""
        return VelocityAverage(
            self.weight.repeat_interleave(repeats, 0),
            self.speed_sum.repeat_interleave(repeats, 0),
            self.velocity_sum.repeat_interleave(repeats, 0),
            self.decay,
        )

    def push(self, speed_mps: Tensor, velocity_mps: Tensor) -> VelocityAverage:
        """The average after one more step of speed ``(B,)`` and velocity ``(B, 2)``."""
        d = self.decay
        return VelocityAverage(
            self.weight * d + 1.0,
            self.speed_sum * d + speed_mps,
            self.velocity_sum * d + velocity_mps,
            d,
        )

    def _speed_numerator(self, speed_estimate: SpeedEstimate) -> Tensor:
        if speed_estimate == "mean_vector":
            return torch.hypot(self.velocity_sum[:, 0], self.velocity_sum[:, 1])
        return self.speed_sum

    def estimate(
        self, no_history_speed_mps: float = 0.0, speed_estimate: SpeedEstimate = "step_mean"
    ) -> ObservedVelocity:
        """The current observed velocity ``(B,)``."""
        check_speed_estimate(speed_estimate)
        total = self.weight
        has = total > 0
        speed = torch.where(
            has,
            self._speed_numerator(speed_estimate) / torch.where(has, total, torch.ones_like(total)),
            torch.full_like(total, no_history_speed_mps),
        )
        heading = wrap_heading(torch.atan2(self.velocity_sum[:, 1], self.velocity_sum[:, 0]))
        return ObservedVelocity(speed, heading, has)

    def estimate_after_push(
        self, speed_estimate: SpeedEstimate = "step_mean"
    ) -> tuple[Tensor, Tensor]:
        """Speed and (unwrapped) heading ``(B,)``, valid once a step was pushed (Σw ≥ 1)."""
        return self._speed_numerator(speed_estimate) / self.weight, torch.atan2(
            self.velocity_sum[:, 1], self.velocity_sum[:, 0]
        )


def observed_velocity(
    observed_xy: Tensor,
    dt_s: float,
    *,
    kernel: Kernel = "exponential",
    time_scale_s: float = 1.5,
    sigma_steps: float = 1.5,
    no_history_speed_mps: float = 0.0,
    speed_estimate: SpeedEstimate = "step_mean",
) -> ObservedVelocity:
    """``getObservedVelocity`` of NaN-padded histories ``(P, T_obs, 2)`` sampled every ``dt_s``.

    See the module docstring for the kernels, the two speed estimates and the handling of
    missing steps.
    """
    check_speed_estimate(speed_estimate)
    if kernel == "exponential":
        return VelocityAverage.from_history(observed_xy, dt_s, time_scale_s).estimate(
            no_history_speed_mps, speed_estimate
        )
    vx, vy, valid = step_velocities(observed_xy, dt_s)
    w = kernel_weights(vx.shape[1], dt_s, kernel, time_scale_s, sigma_steps, dtype=vx.dtype)
    w = w.to(vx.device) * valid
    total = w.sum(1)
    has = total > 0
    sum_vx, sum_vy = (w * vx).sum(1), (w * vy).sum(1)
    numerator = (
        torch.hypot(sum_vx, sum_vy)
        if speed_estimate == "mean_vector"
        else (w * torch.hypot(vx, vy)).sum(1)
    )
    mean_speed = numerator / torch.where(has, total, torch.ones_like(total))
    speed = torch.where(has, mean_speed, torch.full_like(total, no_history_speed_mps))
    heading = wrap_heading(torch.atan2(sum_vy, sum_vx))
    return ObservedVelocity(speed, heading, has)
