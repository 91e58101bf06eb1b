"""Average and final displacement errors (ADE/FDE) at several horizons, arrays in, arrays out.

For a horizon h (steps), rollout j of pedestrian p scores

    ADE_pj(h) = mean_{t=1..h} ‖x̂_pjt − x_pt‖,   FDE_pj(h) = ‖x̂_pjh − x_ph‖,

and each pedestrian reports the minimum over its k rollouts (the best-of-k convention of the
paper's tables) and the mean over them. NaN is "not there": a future shorter than h makes the
pedestrian unscored at h (NaN, counted by :func:`summarize`); a rollout with a NaN position
at or before h (a CLiFF-LHMP rollout that ended) is left out of that pedestrian's min and mean,
as the reference evaluates over the surviving rollouts only.

:func:`expected_min_over_subsets` is the paper's protocol for sampling methods ("averaging over
all possible K output selections from 20 randomly sampled trajectories"), in closed form.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt


class DisplacementErrors(NamedTuple):
    """Per-pedestrian errors in metres, each ``(P, len(horizons))``; NaN where unscored."""

    horizons: tuple[int, ...]
    ade_min: np.ndarray
    ade_mean: np.ndarray
    fde_min: np.ndarray
    fde_mean: np.ndarray


class ErrorSummary(NamedTuple):
    """Means over the scored pedestrians, each ``(len(horizons),)``."""

    horizons: tuple[int, ...]
    ade_min: np.ndarray
    ade_mean: np.ndarray
    fde_min: np.ndarray
    fde_mean: np.ndarray
    num_scored: np.ndarray
    """Pedestrians with a full future and at least one surviving rollout, per horizon."""
    num_unscored: np.ndarray
    """Pedestrians left out at each horizon (future too short or every rollout ended)."""


def rollout_errors(
    predicted_xy: npt.ArrayLike, future_xy: npt.ArrayLike, horizons: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """ADE and FDE of every rollout, each ``(P, k, len(horizons))`` (NaN where unscored).

    Args:
        predicted_xy: ``(P, k, H, 2)`` predicted positions at steps 1..H.
        future_xy: ``(P, H_f, 2)`` true positions at the same steps (NaN-padded at the end).
        horizons: steps h ≥ 1, each ≤ H.
    """
    pred = np.asarray(predicted_xy, dtype=float)
    fut = np.asarray(future_xy, dtype=float)
    if pred.ndim != 4 or pred.shape[-1] != 2 or fut.ndim != 3 or fut.shape[-1] != 2:
        raise ValueError(
            f"expected predicted (P, k, H, 2) and future (P, H_f, 2), got {pred.shape}, {fut.shape}"
        )
    if fut.shape[0] != pred.shape[0]:
        raise ValueError(f"{pred.shape[0]} predicted pedestrians but {fut.shape[0]} futures")
    hs = tuple(int(h) for h in horizons)
    if not hs or min(hs) < 1 or max(hs) > pred.shape[2]:
        raise ValueError(f"horizons must lie in 1..{pred.shape[2]} (the predicted steps), got {hs}")
    steps = min(max(hs), fut.shape[1])
    truth = np.full((fut.shape[0], max(hs), 2), np.nan)
    truth[:, :steps] = fut[:, :steps]
    dist = np.linalg.norm(pred[:, :, : max(hs)] - truth[:, None], axis=-1)  # (P, k, H_max)
    # A NaN anywhere up to h makes the mean NaN, which is what "unscored" should be.
    cum = np.cumsum(dist, axis=-1)
    idx = np.asarray(hs) - 1
    ade = cum[..., idx] / np.asarray(hs, dtype=float)
    fde = dist[..., idx]
    fde = np.where(np.isnan(ade), np.nan, fde)
    return ade, fde


def displacement_errors(
    predicted_xy: npt.ArrayLike, future_xy: npt.ArrayLike, horizons: Sequence[int]
) -> DisplacementErrors:
    """Per-pedestrian min-over-k and mean-over-k ADE/FDE at each horizon (see module doc)."""
    ade, fde = rollout_errors(predicted_xy, future_xy, horizons)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices: unscored, stays NaN
        return DisplacementErrors(
            tuple(int(h) for h in horizons),
            np.nanmin(ade, axis=1),
            np.nanmean(ade, axis=1),
            np.nanmin(fde, axis=1),
            np.nanmean(fde, axis=1),
        )


def summarize(errors: DisplacementErrors) -> ErrorSummary:
    """Means over the pedestrians scored at each horizon, with the counts."""
    scored = np.isfinite(errors.ade_min)
    num = scored.sum(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ade_min, ade_mean, fde_min, fde_mean = (
            np.nanmean(a, axis=0)
            for a in (errors.ade_min, errors.ade_mean, errors.fde_min, errors.fde_mean)
        )
    return ErrorSummary(
        errors.horizons, ade_min, ade_mean, fde_min, fde_mean, num, scored.shape[0] - num
    )


def expected_min_over_subsets(errors: npt.ArrayLike, k: int) -> np.ndarray:
    """Mean of ``min`` over every k-subset of the last axis, ``(..., N)`` → ``(...)``.

    With the N values sorted ascending, v₍ᵢ₎ is the minimum of exactly C(N−i, k−1) of the
    C(N, k) subsets (i = 1..N), so the average is Σᵢ v₍ᵢ₎ C(N−i, k−1) / C(N, k). NaN entries
    (rollouts that ended) are left out: N is the count of finite values per row, and a row
    with fewer than k of them is NaN.
    """
    values = np.sort(np.asarray(errors, dtype=float), axis=-1)  # NaN sorts last
    finite = np.isfinite(values).sum(-1)
    out = np.full(values.shape[:-1], np.nan)
    for n in np.unique(finite):
        if n < k:
            continue
        coef = np.array([math.comb(int(n) - i, k - 1) for i in range(1, int(n) + 1)], dtype=float)
        coef /= math.comb(int(n), k)
        rows = finite == n
        out[rows] = values[rows][..., :n] @ coef
    return out
