"""What the benchmark measures: NLLs per split and zone, per frame, of site maps, of trajectories.

Every function returns result rows (:data:`~egonemo.benchmark.store.Row`): plain dicts of a
``method``, a ``split`` and metric values, the unit that the cell store keeps and the tables
read. The NLLs are those of :mod:`egonemo.evaluate` (the paper's cell-averaged NLL and its
fixed-20° variant over the central 10 m × 10 m, the same over moving samples, the heading
spread), so ``egonemo benchmark`` and ``egonemo evaluate`` agree on every number they share.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from egonemo.benchmark.config import ZONE_EDGES_M
from egonemo.benchmark.store import Row
from egonemo.data.records import ScanRecord
from egonemo.errors import DataError
from egonemo.evaluate import (
    CEILING,
    FLOOR,
    SplitScore,
    fit_floor,
    moving_world_samples,
    score_ceiling,
    score_scans,
    summarize,
)
from egonemo.field import MoDField
from egonemo.model.evaluation import paper_nll
from egonemo.provenance import place_of
from egonemo.yardsticks import MOVING_MIN_SPEED_MPS, BaseFrameView, gap_closed

HEADING_STD_RAD = math.radians(20.0)

FieldOf = Callable[[ScanRecord], MoDField]
"""A scan record → the map to score its samples on (in its base frame)."""

FieldOfScan = Callable[[np.ndarray], MoDField]
"""A scan's points ``(N, 4)`` → the map estimated from it."""

#: The SplitScore fields kept in a result row.
SPLIT_METRICS = (
    "nll",
    "nll_fixed_heading",
    "nll_moving",
    "nll_moving_fixed_heading",
    "heading_std_moving_deg",
    "heading_std_aligned_deg",
    "num_scans",
    "nll_heading_moving",
    "nll_flipped_moving",
    "nll_symmetrised_moving",
    "heading_cover_50",
    "heading_cover_90",
)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def split_row(score: SplitScore, **labels: Any) -> Row:
    """A result row of a split score, with ``labels`` (``seed``, ``input``...) beside it."""
    row: Row = {"method": score.method, "split": score.split, **labels}
    for name in SPLIT_METRICS:
        value = getattr(score, name)
        row[name] = value if isinstance(value, int) else _finite(float(value))
    return row


def score_splits(
    method: str,
    field_of: FieldOf,
    by_split: dict[str, list[ScanRecord]],
    floor_log_prob: float | None = None,
    **labels: Any,
) -> list[Row]:
    """The method's NLLs on every split (:func:`egonemo.evaluate.score_scans`)."""
    rows = []
    for split, records in by_split.items():
        scores = score_scans(field_of, records, HEADING_STD_RAD, floor_log_prob)
        rows.append(split_row(summarize(method, split, scores), **labels))
    return rows


def yardstick_rows(
    train: list[ScanRecord], by_split: dict[str, list[ScanRecord]], by_place: bool = True
) -> list[Row]:
    """The floor (speed prior × uniform heading, fitted on the training samples; on the
    moving ones for the moving columns) and the in-sample ceiling on every split (per place,
    or per sequence where a place's sequences do not share a world frame)."""
    floor_all, floor_moving = fit_floor(train), fit_floor(train, MOVING_MIN_SPEED_MPS)
    rows = []
    for split, records in by_split.items():
        scores = score_scans(
            lambda r: floor_all, records, HEADING_STD_RAD, moving_field_of=lambda r: floor_moving
        )
        rows.append(split_row(summarize(FLOOR, split, scores)))
        ceiling = score_ceiling(records, HEADING_STD_RAD, by_place=by_place)
        rows.append(split_row(summarize(CEILING, split, ceiling)))
    return rows


def with_gap(rows: Iterable[Row]) -> list[Row]:
    """Rows with ``gap_closed``: the share of its split's floor→ceiling gap (moving NLL)."""
    rows = list(rows)
    floor = {r["split"]: r["nll_moving"] for r in rows if r["method"] == FLOOR}
    ceiling = {r["split"]: r["nll_moving"] for r in rows if r["method"] == CEILING}
    out = []
    for r in rows:
        f, c, v = floor.get(r["split"]), ceiling.get(r["split"]), r.get("nll_moving")
        if r["method"] in (FLOOR, CEILING) or f is None or c is None or v is None or f == c:
            out.append(r)
            continue
        out.append({**r, "gap_closed": gap_closed(v, f, c)})
    return out


# --------------------------------------------------------------------------- zones


def zone_of(xy: np.ndarray, edges: Sequence[float] = ZONE_EDGES_M) -> np.ndarray:
    """``(N,)`` zone index of each position (0 for [0, 2.5] m, 1 for (2.5, 5]..., −1 outside):
    the paper's square rings, by the larger of |x| and |y|."""
    r = np.abs(np.asarray(xy, dtype=float)).max(axis=1)
    zone = np.searchsorted(np.asarray(edges[1:]), r, side="left")
    return np.where(r <= edges[-1], zone, -1).astype(np.int64)


def score_zones(
    method: str, field_of: FieldOf, records: list[ScanRecord], split: str, **labels: Any
) -> Row:
    """The cell-averaged NLL and 20° NLL per zone: mean over scans of each scan's value.

    Cells of 0.5 m over the whole 20 m crop; a zone's cells are those its samples fall in.
    """
    n = len(ZONE_EDGES_M) - 1
    values: dict[str, list[float]] = {f"z{i + 1}_{m}": [] for i in range(n) for m in ("nll", "20")}
    for rec in records:
        if len(rec.sample_xy) == 0:
            continue
        zone = zone_of(rec.sample_xy)
        field = field_of(rec)
        for i in range(n):
            keep = zone == i
            if not keep.any():
                continue
            s = paper_nll(
                field,
                rec.sample_xy[keep],
                rec.sample_speed_mps[keep],
                rec.sample_heading_rad[keep],
                heading_std_rad=HEADING_STD_RAD,
                region_m=2.0 * ZONE_EDGES_M[-1],
            )
            values[f"z{i + 1}_nll"].append(s.nll.value)
            values[f"z{i + 1}_20"].append(s.nll_fixed_heading.value)
    row: Row = {"method": method, "split": split, **labels}
    for key, v in values.items():
        finite = [x for x in v if math.isfinite(x)]
        row[key] = float(np.mean(finite)) if finite else None
    return row


# --------------------------------------------------------------------------- occlusion


def static_sequences(records: Iterable[ScanRecord], max_travel_m: float = 0.1) -> set[str]:
    """Sequences whose robot stands still: every scan's position within ``max_travel_m`` of
    the first one's."""
    first: dict[str, np.ndarray] = {}
    moving: set[str] = set()
    for r in records:
        p = r.world_T_base[:2, 3]
        start = first.setdefault(r.sequence, p)
        if float(np.hypot(*(p - start))) > max_travel_m:
            moving.add(r.sequence)
    return set(first) - moving


def people_in_frame(rec: ScanRecord, window_s: float = 0.5) -> int:
    """Distinct tracks with a motion sample within ``window_s`` of the scan (in its crop)."""
    near = np.abs(rec.sample_t_s - rec.t_s) <= window_s
    return len(np.unique(rec.sample_track_id[near]))


def occluded_share(rec: ScanRecord) -> float:
    """Share of the central 10 m × 10 m the LiDAR does not see in this scan."""
    v = np.asarray(rec.visibility, dtype=bool)
    n = v.shape[0]
    c = v[n // 4 : n - n // 4, n // 4 : n - n // 4]
    return float(1.0 - c.mean())


#: The occlusion table's bins: terciles of the factor over the static frames.
TERCILES = ("low", "mid", "high")


def frame_factors(records: list[ScanRecord]) -> dict[str, np.ndarray]:
    """People count and occluded share of each record (the frames of the occlusion table)."""
    return {
        "people": np.array([people_in_frame(r) for r in records], dtype=float),
        "occluded": np.array([occluded_share(r) for r in records], dtype=float),
    }


def tercile_of(values: np.ndarray) -> np.ndarray:
    """``(N,)`` 0, 1, 2: the tercile of each value (ties share the lower bin)."""
    if len(values) == 0:
        return np.zeros(0, dtype=np.int64)
    edges = np.quantile(values, [1.0 / 3.0, 2.0 / 3.0])
    return np.searchsorted(edges, values, side="right").clip(0, 2).astype(np.int64)


def score_frames(
    method: str, field_of: FieldOf, records: list[ScanRecord], split: str, **labels: Any
) -> Row:
    """Per-frame NLL against the number of people and the occluded area, on static-robot
    frames: the mean NLL per tercile of each factor and Spearman's ρ between factor and NLL."""
    frames, nll = [], []
    for rec in records:
        if len(rec.sample_xy) == 0:
            continue
        s = paper_nll(
            field_of(rec), rec.sample_xy, rec.sample_speed_mps, rec.sample_heading_rad
        ).nll
        if math.isfinite(s.value):
            frames.append(rec)
            nll.append(s.value)
    row: Row = {"method": method, "split": split, "frames": len(frames), **labels}
    values = np.asarray(nll, dtype=float)
    for factor, x in frame_factors(frames).items():
        bins = tercile_of(x)
        for b, name in enumerate(TERCILES):
            row[f"{factor}_{name}"] = float(values[bins == b].mean()) if (bins == b).any() else None
        rho = spearmanr(x, values).statistic if len(values) > 2 and np.ptp(x) > 0 else math.nan
        row[f"{factor}_rho"] = _finite(float(rho))
    return row


# --------------------------------------------------------------------------- site maps


def site_samples(
    train: list[ScanRecord],
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per place, the distinct motion samples of its training records (world frame)."""
    by_place: dict[str, list[ScanRecord]] = {}
    for r in train:
        by_place.setdefault(place_of(r.sequence), []).append(r)
    return {p: moving_world_samples(recs, 0.0) for p, recs in sorted(by_place.items())}


def in_base_frame(world_field: MoDField, world_T_train: np.ndarray | None) -> FieldOf:
    """A site map of the training sequences' world frame, seen from each test scan's base."""

    def field_of(rec: ScanRecord) -> MoDField:
        pose = (
            rec.world_T_base
            if world_T_train is None
            else (np.linalg.inv(world_T_train) @ rec.world_T_base)
        )
        return BaseFrameView(world_field, pose)

    return field_of


# --------------------------------------------------------------------------- trajectories

#: Trajectory methods: name in the table → (predictor, observed-speed setting of CV).
TRAJECTORY_METHODS = {"cvm": "constant velocity", "hmp": "EgoNeMo-HMP", "cliff-lhmp": "CLiFF-LHMP"}


def trajectory_rows(
    groups: Sequence[
        tuple[Sequence[Any], Callable[[np.ndarray], MoDField] | None, MoDField | None]
    ],
    methods: Sequence[str],
    map_name: str,
    horizons: Sequence[int],
    split: str,
    **labels: Any,
) -> list[Row]:
    """minADE/minFDE (k = 3) of each method over groups of sequences, each with its maps.

    A group is ``(sequences, field_of_scan, fixed_field)``: maps estimated per scan (EgoNeMo)
    or one map in the world frame (a place's CLiFF-map). Only pedestrians whose current
    position the map covers are predicted, by every method alike (constant velocity too, so
    its row is the yardstick on the same windows). Means over groups are weighted by the
    pedestrians each scores at a horizon.
    """
    from egonemo.predict.baselines import CVMConfig
    from egonemo.predict.evaluate import MethodConfig
    from egonemo.predict.on_dataset import predict_on_sequences
    from egonemo.predict.tracks import WindowConfig

    # Constant velocity with the observed speed EgoNeMo-HMP's default uses (mean-vector
    # length): the yardstick differs from HMP in the map alone.
    method_cfg = MethodConfig(cvm=CVMConfig(observed_speed="mean_vector"))
    windows = WindowConfig(future_steps=max(horizons))
    sums = {m: np.zeros((2, len(horizons))) for m in methods}
    counts = {m: np.zeros(len(horizons)) for m in methods}
    num_windows = 0
    for sequences, field_of_scan, fixed in groups:
        try:
            results, pooled = predict_on_sequences(
                sequences, methods, horizons, field_of_scan, fixed, windows, method_cfg
            )
        except DataError:  # no window in this group (tracks too short, none on the map)
            continue
        num_windows += len(pooled.windows.track_id)
        for res in results:
            s = res.summary
            n = np.asarray(s.num_scored, dtype=float)
            sums[res.method][0] += np.nan_to_num(s.ade_min) * n
            sums[res.method][1] += np.nan_to_num(s.fde_min) * n
            counts[res.method] += n
    rows = []
    for m in methods:
        row: Row = {
            "method": f"{TRAJECTORY_METHODS[m]} ({map_name})"
            if m != "cvm"
            else TRAJECTORY_METHODS[m],
            "split": split,
            "windows": num_windows,
            **labels,
        }
        for i, h in enumerate(horizons):
            n = counts[m][i]
            row[f"ade@{h}"] = float(sums[m][0][i] / n) if n > 0 else None
            row[f"fde@{h}"] = float(sums[m][1][i] / n) if n > 0 else None
            row[f"n@{h}"] = int(n)
        rows.append(row)
    return rows
