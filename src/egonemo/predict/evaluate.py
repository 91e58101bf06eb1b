"""Run a predictor over evaluation windows and score it: ADE/FDE per horizon, with counts.

Windows that end at the same time share one map: ``map_for(t_now_s)`` returns the MoDField to
predict on (for EgoNeMo, the estimate from the scan at that time; for a CLiFF-map CSV, the
same map every time), optionally with the pose ``map_T_tracks`` that takes track coordinates
into the map's frame. Errors are computed in the map's frame: ADE and FDE do not change under
a rigid transform, so nothing needs to be mapped back.

Nothing is dropped silently. Besides the per-horizon counts of scored and unscored windows
(a future shorter than the horizon), :class:`EvaluationCounts` reports windows whose current
position is outside the map's support, windows whose true future leaves it before the largest
horizon (they are still scored: the predictor falls back where the map has no support) and
the fraction of predicted steps that used the fallback.

For CLiFF-LHMP, ``n_rollouts`` (20) samples are drawn per window and the best-of-k errors are
the mean over all k-subsets of them (:func:`~egonemo.predict.metrics.expected_min_over_subsets`,
the paper's protocol); the mean errors average all samples.
"""

from __future__ import annotations

import csv
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
import torch

from egonemo.field import MoDField
from egonemo.predict._rollout import Rollouts
from egonemo.predict.baselines import (
    CliffLHMPConfig,
    CVMConfig,
    cliff_lhmp_rollouts,
    constant_velocity_rollouts,
)
from egonemo.predict.hmp import HMPConfig, rollout_hmp
from egonemo.predict.metrics import (
    DisplacementErrors,
    ErrorSummary,
    displacement_errors,
    expected_min_over_subsets,
    rollout_errors,
    summarize,
)
from egonemo.predict.tracks import Windows

Method = Literal["hmp", "cliff-lhmp", "cvm"]
METHODS: tuple[str, ...] = ("hmp", "cliff-lhmp", "cvm")


class WindowMap(NamedTuple):
    """The map for the windows that end at one time."""

    field: MoDField
    map_T_tracks: np.ndarray | None = None
    """(4, 4) planar pose taking track coordinates into the field's frame; None: the same."""


MapProvider = Callable[[float], "WindowMap | MoDField"]
"""``t_now_s`` → the map (or a :class:`WindowMap`) for the windows whose last observed step is
at that time."""


@dataclass(frozen=True)
class MethodConfig:
    """The predictors' parameters for an evaluation."""

    k: int = 3
    """Outputs per pedestrian that best-of-k errors choose from."""
    cliff_rollouts: int = 20
    """Samples per pedestrian drawn by CLiFF-LHMP (best-of-k averages over their k-subsets)."""
    hmp: HMPConfig = field(default_factory=HMPConfig)
    """EgoNeMo-HMP."""
    cliff_lhmp: CliffLHMPConfig = field(default_factory=CliffLHMPConfig)
    """CLiFF-LHMP."""
    cvm: CVMConfig = field(default_factory=CVMConfig)
    """Constant velocity."""


@dataclass(frozen=True)
class EvaluationCounts:
    """What the evaluation saw besides the errors."""

    windows: int
    """Windows evaluated."""
    maps: int
    """Distinct maps (times) predicted on."""
    start_outside: int
    """Windows whose current position is outside the map's support."""
    future_leaves_support: int
    """Windows whose true future leaves the map's support within the largest horizon."""
    fallback_fraction: float
    """Fraction of predicted steps (up to the largest horizon) without a usable map mode."""


@dataclass(frozen=True)
class EvaluationResult:
    """One method's scores."""

    method: str
    k: int
    errors: DisplacementErrors
    """Per window."""
    summary: ErrorSummary
    """Means over the scored windows, per horizon."""
    counts: EvaluationCounts


def _transform_xy(pose: np.ndarray | None, xy: np.ndarray) -> np.ndarray:
    if pose is None:
        return xy
    return np.asarray(xy @ pose[:2, :2].T + pose[:2, 3])


def _rollouts(
    method: str,
    field_: MoDField,
    observed: torch.Tensor,
    dt_s: float,
    horizon: int,
    cfg: MethodConfig,
    generator: torch.Generator,
) -> Rollouts:
    if method == "hmp":
        return rollout_hmp(field_, observed, dt_s, horizon, cfg.k, cfg.hmp)
    if method == "cvm":
        return constant_velocity_rollouts(field_, observed, dt_s, horizon, cfg.k, cfg.cvm)
    if method == "cliff-lhmp":
        return cliff_lhmp_rollouts(
            field_, observed, dt_s, horizon, cfg.cliff_rollouts, cfg.cliff_lhmp, generator
        )
    raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")


def evaluate(
    windows: Windows,
    map_for: MapProvider,
    method: str,
    horizons: Sequence[int],
    dt_s: float,
    config: MethodConfig | None = None,
) -> EvaluationResult:
    """Predict every window with ``method`` on its map and score ADE/FDE at ``horizons``."""
    cfg = config or MethodConfig()
    hs = tuple(int(h) for h in horizons)
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    if max(hs) > windows.future_xy.shape[1]:
        raise ValueError(
            f"horizon {max(hs)} exceeds the {windows.future_xy.shape[1]} future steps kept per "
            "window; cut the windows with future_steps >= the largest horizon"
        )
    num = len(windows.t_now_s)
    width = cfg.cliff_rollouts if method == "cliff-lhmp" else cfg.k
    predicted = np.full((num, width, max(hs), 2), np.nan)
    future = np.full((num, max(hs), 2), np.nan)
    start_outside = leaves = fallback_steps = 0
    generator = torch.Generator().manual_seed(cfg.cliff_lhmp.seed)
    times = np.unique(windows.t_now_s)
    with torch.inference_mode():
        for t_now in times:
            rows = np.flatnonzero(windows.t_now_s == t_now)
            answer = map_for(float(t_now))
            wmap = answer if isinstance(answer, WindowMap) else WindowMap(answer)
            obs = _transform_xy(wmap.map_T_tracks, windows.observed_xy[rows])
            fut = _transform_xy(wmap.map_T_tracks, windows.future_xy[rows, : max(hs)])
            roll = _rollouts(
                method, wmap.field, torch.as_tensor(obs), dt_s, max(hs), cfg, generator
            )
            predicted[rows] = roll.xy.cpu().numpy()
            future[rows] = fut
            fallback_steps += int(roll.fallback.sum())
            start_outside += int((~np.asarray(wmap.field.contains(obs[:, -1]), bool)).sum())
            finite = np.isfinite(fut).all(-1)
            inside = np.ones_like(finite)
            if finite.any():
                inside[finite] = np.asarray(wmap.field.contains(fut[finite]), dtype=bool)
            leaves += int((~inside).any(-1).sum())

    if method == "cliff-lhmp":
        ade, fde = rollout_errors(predicted, future, hs)  # (W, N, len(hs))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # unscored windows stay NaN
            errors = DisplacementErrors(
                hs,
                expected_min_over_subsets(np.moveaxis(ade, 1, -1), cfg.k),
                np.nanmean(ade, axis=1),
                expected_min_over_subsets(np.moveaxis(fde, 1, -1), cfg.k),
                np.nanmean(fde, axis=1),
            )
    else:
        errors = displacement_errors(predicted, future, hs)
    counts = EvaluationCounts(
        windows=num,
        maps=len(times),
        start_outside=start_outside,
        future_leaves_support=leaves,
        fallback_fraction=fallback_steps / max(1, num * width * max(hs)),
    )
    return EvaluationResult(method, cfg.k, errors, summarize(errors), counts)


CSV_COLUMNS = (
    "method",
    "k",
    "horizon",
    "ade_min_m",
    "ade_mean_m",
    "fde_min_m",
    "fde_mean_m",
    "num_scored",
    "num_unscored",
)


def result_rows(result: EvaluationResult) -> list[tuple[str | int | float, ...]]:
    """One row per horizon, in the order of :data:`CSV_COLUMNS`."""
    s = result.summary
    return [
        (
            result.method,
            result.k,
            h,
            float(s.ade_min[i]),
            float(s.ade_mean[i]),
            float(s.fde_min[i]),
            float(s.fde_mean[i]),
            int(s.num_scored[i]),
            int(s.num_unscored[i]),
        )
        for i, h in enumerate(s.horizons)
    ]


def write_csv(path: str | os.PathLike[str], results: Sequence[EvaluationResult]) -> None:
    """Write the per-horizon rows of several results to one CSV file."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with target.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for result in results:
            writer.writerows(result_rows(result))


def format_table(results: Sequence[EvaluationResult]) -> str:
    """A plain-text table: per method, ADE/FDE (min over k, and mean) at every horizon."""
    if not results:
        return ""
    horizons = results[0].summary.horizons
    head = f"{'method':<12}{'k':>3}  " + "".join(f"{'T=' + str(h):>26}" for h in horizons)
    sub = f"{'':<12}{'':>3}  " + "".join(f"{'ADE min/mean  FDE min/mean':>26}" for _ in horizons)
    lines = [head, sub]
    for r in results:
        s = r.summary
        cells = "".join(
            f"{s.ade_min[i]:>7.2f}/{s.ade_mean[i]:<5.2f}{s.fde_min[i]:>8.2f}/{s.fde_mean[i]:<5.2f}"
            for i in range(len(horizons))
        )
        lines.append(f"{r.method:<12}{r.k:>3}  {cells}")
    lines.append(
        "scored windows per horizon: "
        + ", ".join(
            f"T={h}: {n}" for h, n in zip(horizons, results[0].summary.num_scored, strict=True)
        )
    )
    c = results[0].counts
    lines.append(
        f"{c.windows} windows on {c.maps} maps; current position outside the map: "
        f"{c.start_outside}; true future leaves the map: {c.future_leaves_support}"
    )
    for r in results:
        lines.append(f"{r.method}: {100 * r.counts.fallback_fraction:.1f}% of steps fell back")
    return "\n".join(lines)
