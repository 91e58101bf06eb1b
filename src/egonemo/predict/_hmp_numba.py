"""One EgoNeMo-HMP step for all rollouts as a single compiled loop (CPU backend).

The torch step in :mod:`egonemo.predict.hmp` is ~150 tensor operations on tensors of a few
hundred elements, so on a CPU its cost is per-op dispatch (≈1 µs each), not arithmetic. This
kernel does the same arithmetic (reweighting, mode selection, heading blend, velocity
average) in one numba call per step: the map query stays in torch, everything after it is
here. It must stay equal to the torch step; ``tests/predict/test_hmp.py`` checks both paths
against each other for every option.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

ANCHORS = {"appendix": 0, "observed": 1, "previous": 2}
FALLBACKS = {"constant_velocity": 0, "stop": 1, "end": 2}
TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def _wrap_residual(x: float) -> float:
    return (x + math.pi) % TWO_PI - math.pi


@njit(cache=True)
def hmp_step(
    t: int,
    log_w: np.ndarray,
    mu_s: np.ndarray,
    mu_a: np.ndarray,
    sd_s: np.ndarray,
    sd_a: np.ndarray,
    rho: np.ndarray,
    support: np.ndarray,
    pos: np.ndarray,
    speed: np.ndarray,
    heading: np.ndarray,
    obs_speed: np.ndarray,
    obs_heading: np.ndarray,
    mode_v: np.ndarray,
    assigned: np.ndarray,
    rank: np.ndarray,
    sums: np.ndarray,
    out_xy: np.ndarray,
    out_speed: np.ndarray,
    out_heading: np.ndarray,
    out_fallback: np.ndarray,
    dt_s: float,
    decay: float,
    speed_var: float,
    heading_var: float,
    w_th: float,
    beta: float,
    anchor: int,
    speed_from_mode: bool,
    match_prior: bool,
    velocity_from_map: bool,
    fallback: int,
    speed_from_vector: bool,
) -> None:
    """Advance every rollout b by one step, in place (see :func:`rollout_hmp`'s loop).

    Mixture arrays are ``(B, K)``; ``pos`` ``(B, 2)`` is x_t on entry and x_{t+1} on exit;
    ``sums`` ``(B, 4)`` holds Σw, Σwρ, Σw v_x, Σw v_y; ``mode_v`` ``(B, 2)``.
    """
    num_roll, num_comp = log_w.shape
    logit = np.empty(num_comp)
    weight = np.empty(num_comp)
    post_s = np.empty(num_comp)
    post_a = np.empty(num_comp)
    usable = np.empty(num_comp, dtype=np.bool_)
    for b in range(num_roll):
        m_s, m_a = speed[b], heading[b]
        has_nan = False
        top = -np.inf
        for k in range(num_comp):
            cov = rho[b, k] * sd_s[b, k] * sd_a[b, k]
            a11 = sd_s[b, k] * sd_s[b, k] + speed_var
            a22 = sd_a[b, k] * sd_a[b, k] + heading_var
            det = a11 * a22 - cov * cov
            d_s = m_s - mu_s[b, k]
            d_a = _wrap_residual(m_a - mu_a[b, k])
            u1 = (a22 * d_s - cov * d_a) / det
            u2 = (a11 * d_a - cov * d_s) / det
            logit[k] = log_w[b, k] - 0.5 * (d_s * u1 + d_a * u2 + math.log(det))
            post_s[k] = m_s - speed_var * u1
            post_a[k] = m_a - heading_var * u2
            if math.isnan(logit[k]):
                has_nan = True
            elif logit[k] > top:
                top = logit[k]
        # Softmax as torch computes it: any NaN (or all −inf) makes the whole row NaN.
        total = 0.0
        for k in range(num_comp):
            weight[k] = math.exp(logit[k] - top)
            total += weight[k]
        n_usable = 0
        for k in range(num_comp):
            weight[k] = np.nan if has_nan or top == -np.inf else weight[k] / total
            usable[k] = weight[k] > w_th and support[b]
            n_usable += usable[k]
        has_mode = n_usable > 0

        chosen = 0
        if has_mode:
            if assigned[b]:
                best = np.inf
                for k in range(num_comp):
                    if not usable[k]:
                        continue
                    s = mu_s[b, k] if match_prior else post_s[k]
                    a = mu_a[b, k] if match_prior else post_a[k]
                    dist = math.hypot(
                        s * math.cos(a) - mode_v[b, 0], s * math.sin(a) - mode_v[b, 1]
                    )
                    if dist < best:
                        best, chosen = dist, k
            else:
                # The (rank mod n)-th heaviest usable component, ties to the lower index.
                target = rank[b] % n_usable
                taken = np.zeros(num_comp, dtype=np.bool_)
                for _ in range(target + 1):
                    best_w = -1.0
                    for k in range(num_comp):
                        if usable[k] and not taken[k] and weight[k] > best_w:
                            best_w, chosen = weight[k], k
                    taken[chosen] = True

        fell_back = not has_mode
        if has_mode:
            v_s = mu_s[b, chosen] if velocity_from_map else post_s[chosen]
            v_a = mu_a[b, chosen] if velocity_from_map else post_a[chosen]
            m_speed = max(v_s, 0.0)
            ref = heading[b] if anchor == 2 else obs_heading[b]
            base = obs_heading[b] if anchor == 1 else heading[b]
            delta = _wrap_residual(v_a - ref)
            heading[b] = base + math.exp(-beta * delta * delta) * delta
            speed[b] = m_speed if speed_from_mode else obs_speed[b]
            s = mu_s[b, chosen] if match_prior else post_s[chosen]
            a = mu_a[b, chosen] if match_prior else post_a[chosen]
            mode_v[b, 0] = s * math.cos(a)
            mode_v[b, 1] = s * math.sin(a)
            assigned[b] = True
        elif fallback == 1:
            speed[b] = 0.0

        out_xy[b, t, 0] = pos[b, 0]
        out_xy[b, t, 1] = pos[b, 1]
        out_speed[b, t] = speed[b]
        out_heading[b, t] = heading[b]
        out_fallback[b, t] = fell_back

        vx = speed[b] * math.cos(heading[b])
        vy = speed[b] * math.sin(heading[b])
        pos[b, 0] += dt_s * vx
        pos[b, 1] += dt_s * vy
        sums[b, 0] = sums[b, 0] * decay + 1.0
        sums[b, 1] = sums[b, 1] * decay + speed[b]
        sums[b, 2] = sums[b, 2] * decay + vx
        sums[b, 3] = sums[b, 3] * decay + vy
        if speed_from_vector:
            obs_speed[b] = math.hypot(sums[b, 2], sums[b, 3]) / sums[b, 0]
        else:
            obs_speed[b] = sums[b, 1] / sums[b, 0]
        obs_heading[b] = math.atan2(sums[b, 3], sums[b, 2])
