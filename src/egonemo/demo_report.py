"""The demo's report: tables, the paper's figures per unknown location, configs, commands."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from egonemo import plots
from egonemo.config import config_to_yaml
from egonemo.data.dataset import DatasetConfig, ScanRecordDataset
from egonemo.data.records import ScanRecord
from egonemo.evaluate import SENSE_HEADER, TABLE_HEADER, sense_cells, table_cells
from egonemo.geometry import invert, transform_points, transform_vectors
from egonemo.provenance import place_of
from egonemo.report import Report

if TYPE_CHECKING:
    from egonemo.data.sequence import Sequence as DataSequence
    from egonemo.demo import DemoConfig, DemoProfile, PredictionSet
    from egonemo.evaluate import SplitScore
    from egonemo.predict.on_dataset import PooledWindows


def middle_records(cache: Path, split: str) -> dict[str, ScanRecord]:
    """For each location of ``split``, the middle scan of its first sequence."""
    ds = ScanRecordDataset(
        cache, DatasetConfig(splits=(split,), random_rotation=False, grid_sampling=False)
    )
    by_seq: dict[str, list[int]] = {}
    for i in range(len(ds)):
        by_seq.setdefault(ds.record(i).sequence, []).append(i)
    chosen: dict[str, ScanRecord] = {}
    for seq in sorted(by_seq):
        loc = place_of(seq)
        if loc not in chosen:
            idx = by_seq[seq]
            chosen[loc] = ds.record(idx[len(idx) // 2])
    return chosen


def ground_truth_flow(data: Path, rec: ScanRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The simulator's walkers of the whole sequence, in the scan's base frame."""
    from egonemo.sim import load_ground_truth

    gt = load_ground_truth(data, rec.sequence)
    walking = gt.tracks[gt.tracks["mode"] == 0]
    base_T_world = invert(rec.world_T_base)
    xy = transform_points(base_T_world, np.column_stack([walking["x"], walking["y"]]))
    v = transform_vectors(base_T_world, np.column_stack([walking["vx"], walking["vy"]]))
    return xy, np.hypot(v[:, 0], v[:, 1]), np.arctan2(v[:, 1], v[:, 0])


def location_figure(rec: ScanRecord, fields: dict[str, Any], data: Path, family: str) -> Figure:
    """The paper's picture set for one scan: inputs, truth, prediction and scores."""
    ours = fields["ours"]
    fig, axes = plt.subplots(2, 4, figsize=(20, 9.5))
    plots.plot_lidar_bev(axes[0, 0], rec.points, title="LiDAR scan (height)")
    plots.plot_visibility(axes[0, 1], rec.visibility, title="visibility mask")
    xy, speed, heading = ground_truth_flow(data, rec)
    plots.plot_flow(axes[0, 2], xy, speed, heading, title="true flow (simulator)")
    plots.plot_flow(
        axes[0, 3],
        rec.sample_xy,
        rec.sample_speed_mps,
        rec.sample_heading_rad,
        title="observed motion samples (test)",
    )
    # Arrows fade with Ours' own frequency score; the Motion baseline has no frequency head, so
    # its arrows are drawn where the scan saw.
    frequency = ours.frequency_map().cpu().numpy()
    plots.plot_motion_map(
        axes[1, 0],
        ours,
        cell_m=1.0,
        title="Ours: motion map",
        frequency=frequency,
        points=rec.points,
        caption=False,
    )
    plots.add_colour_wheel(axes[1, 0])
    plots.plot_motion_map(
        axes[1, 1],
        fields["motion"],
        cell_m=1.0,
        title="Motion baseline: motion map",
        visible=np.asarray(rec.visibility),
        points=rec.points,
        caption=False,
    )
    plots.plot_frequency_map(axes[1, 2], frequency, title="Ours: frequency")
    nll = -ours.log_prob(rec.sample_xy, rec.sample_speed_mps, rec.sample_heading_rad)
    plots.plot_nll_map(axes[1, 3], rec.sample_xy, nll, title="Ours: NLL per 0.5 m cell")
    fig.suptitle(f"{place_of(rec.sequence)} ({family}), never seen in training", fontsize=15)
    fig.tight_layout()
    return fig


def prediction_figure(
    estimator: Any, unknown: Sequence[DataSequence], pooled: PooledWindows, horizon: int
) -> Figure | None:
    """Predictions of the busiest scene of the unknown locations over its motion map."""
    from egonemo.predict import predict_trajectories
    from egonemo.predict.evaluate import WindowMap
    from egonemo.predict.on_dataset import SEQUENCE_TIME_BLOCK_S, in_map_frame
    from egonemo.predict.plot import plot_predictions
    from egonemo.predict.tracks import busiest_scene

    windows = pooled.windows
    idx = busiest_scene(windows, max_windows=6)
    if len(idx) == 0:
        return None
    t = float(windows.t_now_s[idx[0]])
    window_map = pooled.map_for(t)
    block = int(t // SEQUENCE_TIME_BLOCK_S)
    if not isinstance(window_map, WindowMap) or window_map.map_T_tracks is None:
        return None
    field, pose = window_map.field, window_map.map_T_tracks

    observed = in_map_frame(pose, windows.observed_xy[idx])
    future = in_map_frame(pose, windows.future_xy[idx][:, :horizon])
    predicted = predict_trajectories(field, observed, dt_s=1 / 3, horizon=horizon, k=3)
    fig, ax = plt.subplots(figsize=(9, 9))
    plot_predictions(ax, field, observed, predicted, future, extent=(-10, 10, -10, 10), cell_m=1.0)
    ax.set_title(f"EgoNeMo-HMP on {unknown[block].name}: {len(idx)} pedestrians, {horizon} steps")
    return fig


def _fmt(value: float, spread: float | None = None) -> str:
    if math.isnan(value):
        return "–"
    return f"{value:.2f}" if spread is None else f"{value:.2f} ({spread:.2f})"


def write_report(
    *,
    out: Path,
    cfg: DemoConfig,
    profile: DemoProfile,
    sim_cfg: Any,
    data: Path,
    cache: Path,
    checkpoints: dict[str, Path],
    nll_rows: list[SplitScore],
    predictions_by_part: dict[str, PredictionSet],
    elapsed_s: float,
) -> tuple[Path, Path]:
    """Figures, tables, configs and commands → ``report.md`` and ``report.html``."""
    import yaml

    from egonemo.demo import PREDICT_SPLITS
    from egonemo.model.estimator import MoDEstimator

    splits = yaml.safe_load((data / "splits.yaml").read_text())
    families: dict[str, str] = splits["locations"]
    estimators = {
        n: MoDEstimator.from_checkpoint(p, device=cfg.device, rotations=cfg.rotations)
        for n, p in checkpoints.items()
    }

    rep = Report("EgoNeMo demo: maps of pedestrian dynamics from one LiDAR scan")
    unknown_locs = sorted({place_of(s) for s in splits["test_unknown"]})
    train_locs = sorted({place_of(s) for s in splits["train"]})
    kinds = ", ".join(sorted(set(families.values())))
    rep.paragraph(
        f"A synthetic world of {len(families)} locations ({kinds}) "
        f"was simulated in the JRDB on-disk format and read back through the JRDB reader. Models "
        f"were trained on {len(splits['train'])} sequences at {len(train_locs)} locations and "
        f"tested on {len(splits['test_known'])} new sequences at training locations (known) and "
        f"on {len(splits['test_unknown'])} sequences at {len(unknown_locs)} locations never used "
        f"for training (unknown): "
        + ", ".join(f"`{loc}` ({families[loc]})" for loc in unknown_locs)
        + f". The whole run took {elapsed_s / 60:.1f} minutes"
        + (" (`--quick`)." if cfg.quick else ".")
    )
    rep.paragraph(
        "Each map is estimated from one scan alone. The networks are narrower than the paper's "
        "and run their convolutions at 0.4 m (features upsampled to the 0.2 m grid), and they "
        f"are trained for {cfg.epochs or profile.epochs} epochs at a learning rate of 5e-3 "
        "with warm-up and cosine decay (the paper: 100 epochs at 1e-3) so that the demo runs "
        "on a laptop CPU, with the CPU recipe of docs/model.md: mean headings from 2-vectors, "
        "an auxiliary heading-bin loss, bfloat16 convolutions where the CPU has bfloat16 "
        "instructions (deviations from the paper that "
        "help the motion head learn direction in few steps). Each model is scored with its "
        "final weights (`last.ckpt`). The paper's full-size presets are "
        "`egonemo train --preset ...` without the overrides in the configs below."
        + (
            f" Every scan is read under {cfg.rotations} turns about the sensor and the maps "
            "averaged (test-time rotations, not the paper's: docs/model.md)."
            if cfg.rotations > 1
            else ""
        )
    )

    rep.heading("Negative log-likelihood (the paper's protocol) against a floor and a ceiling")
    rep.paragraph(
        "Per scan, the NLL of the motion samples recorded around it is averaged within 0.5 m "
        "cells of the central 10 m × 10 m and then over cells; the table gives the mean over "
        "every second scan of each split (neighbouring scans see the same people from nearby "
        'poses; standard deviation over scans in brackets). "20° var" fixes every '
        "component's heading standard deviation at 20° and its correlation at 0. The moving "
        "columns score only samples at least 0.3 m/s fast, so that standing people do not "
        "decide the result. The floor is a Gaussian speed fitted on training motion times a "
        "uniform heading; the ceiling a site map fitted in-sample on each test location's own "
        "moving samples (1 m cells); the reference one mixture fitted to all training motion. "
        '"Gap closed" is the share of the floor→ceiling gap of the moving NLL a method closes; '
        '"heading std" the weight-averaged heading standard deviation of its mixtures at the '
        "moving samples (a uniform heading has 104°), then its median where the true flow is "
        "aligned (1 m cells with at least 5 moving samples whose headings have a mean resultant "
        "length of at least 0.8; the median over scans). `test_unknown_families` are locations of "
        "families never used in training, `test_unknown_locations` new places of trained "
        "families (the demo scores these two parts; `egonemo evaluate` also scores the pooled "
        "`test_unknown`, which is both)."
    )
    rep.table(list(TABLE_HEADER), [table_cells(r) for r in nll_rows])

    rep.heading("Sense and calibration of the moving samples", level=3)
    rep.paragraph(
        "A scan shows the axis along which people walk; which way they go along it is a "
        "convention it cannot show. The heading marginal scores the headings alone against a "
        "uniform heading's ln 2π = 1.84; turning every heading by π (the flip test) and the "
        "map read symmetrised (each mode split half-and-half with its reverse) say how much "
        "of a gain is axis and how much sense: a map worse than its own symmetrised reading "
        "asserts a sense the recording does not have. A calibrated map has 50 % and 90 % of "
        "the moving samples inside its central 50 % and 90 % heading regions (the plot below "
        "draws every level)."
    )
    rep.table(list(SENSE_HEADER), [sense_cells(r) for r in nll_rows if r.num_moving])
    curves = plots.reliability_curves(nll_rows)
    if curves:
        calibration, ax = plt.subplots(figsize=(5.5, 5.5))
        plots.plot_reliability(ax, curves)
        rep.figure(calibration, "reliability", "Heading calibration of the moving samples.")
        plt.close(calibration)

    rep.heading("Trajectory prediction on the unknown locations")
    rep.paragraph(
        "Tracks resampled to 3 fps, up to 7 observed steps, the map estimated from the scan "
        "nearest to the last observed step. ADE/FDE in metres; min is the best of k = 3 "
        "outputs (for CLiFF-LHMP averaged over the 3-subsets of its 20 samples), mean averages "
        "all outputs. One table for the locations of held-out families and one for new "
        "locations of trained families."
    )
    horizons: list[int] = []
    for part, (predictions, pooled, sequences) in predictions_by_part.items():
        horizons = list(predictions[0].summary.horizons)
        rep.paragraph(f"**{part}** ({len(sequences)} sequences):")
        head = ["method"] + [
            f"T={h} {m}" for h in horizons for m in ("ADE min", "FDE min", "ADE mean")
        ]
        rows = []
        for res in predictions:
            summ = res.summary
            cells = [res.method]
            for i in range(len(horizons)):
                cells += [
                    _fmt(float(summ.ade_min[i])),
                    _fmt(float(summ.fde_min[i])),
                    _fmt(float(summ.ade_mean[i])),
                ]
            rows.append(cells)
        rep.table(head, rows)
        counts = predictions[0].counts
        total_tracks = sum(c.tracks for c in pooled.counts)
        short = sum(c.tracks_too_short for c in pooled.counts)
        scored = ", ".join(
            f"T={h}: {int(predictions[0].summary.num_scored[i])}" for i, h in enumerate(horizons)
        )
        rep.paragraph(
            f"{total_tracks} tracks gave {len(pooled.windows.track_id) + pooled.outside_map} "
            f"windows ({short} tracks too short for one); {pooled.outside_map} start outside "
            f"the 20 m crop of their scan and are not predicted; windows scored per horizon: "
            f"{scored}. Of the predicted steps, {100 * counts.fallback_fraction:.0f}% left the "
            f"crop and continued at constant velocity ({counts.future_leaves_support} windows' "
            "true futures leave it)."
        )
    if predictions_by_part:
        _, pooled, sequences = next(iter(predictions_by_part.values()))
        fig = prediction_figure(estimators["ours"], sequences, pooled, max(horizons))
        if fig is not None:
            rep.figure(
                fig,
                "predictions",
                "EgoNeMo-HMP rollouts (orange, the heaviest mode thicker) from the observed "
                "steps (black) against the true futures (dashed blue), over the motion map of "
                "that scan.",
            )
            plt.close(fig)

    rep.heading("The unknown locations")
    rep.paragraph(
        "Top: the input scan coloured by height (navy low, yellow high), its visibility mask, "
        "the simulator's true walking flow over the whole sequence and the observed motion "
        "samples the NLL scores. Bottom: the motion maps of Ours and of the Motion baseline "
        "over the scan's walls in grey (one arrow per mode and 1 m cell; length = speed, hue = "
        "heading as on the wheel: right red, up light green, left cyan, down purple; opacity = "
        "weight × Ours' frequency score relative to its highest, none below a score of 0.05, and "
        "for the Motion baseline, which "
        "predicts no frequency, weight where the scan saw), Ours' frequency map and its NLL "
        "per cell."
    )
    for loc, rec in middle_records(cache, "test_unknown").items():
        fields = {n: e.estimate(np.asarray(rec.points)) for n, e in estimators.items()}
        fig = location_figure(rec, fields, data, families.get(loc, "?"))
        rep.figure(fig, f"unknown-{loc}", f"{loc} ({families.get(loc, '?')}), scan {rec.frame_id}.")
        plt.close(fig)

    rep.heading("Training")
    fig, ax = plt.subplots(figsize=(9, 4.5))
    plots.plot_training_curves(ax, {n: out / "runs" / n for n in checkpoints})
    rep.figure(
        fig,
        "training",
        "Training loss per step and the sanity NLL on held-out training sequences per epoch.",
    )
    plt.close(fig)

    rep.heading("Reproduce every number")
    cfg_dir = out / "configs"
    commands = [
        f"egonemo simulate --config {cfg_dir / 'simulate.yaml'}",
        f"egonemo preprocess --data {data} --out {cache}",
        *(f"egonemo train --config {cfg_dir / f'train-{n}.yaml'}" for n in checkpoints),
        f"egonemo evaluate --config {cfg_dir / 'evaluate.yaml'}",
        *(
            f"egonemo predict --checkpoint {checkpoints['ours']} --data {data} --split {part} "
            f"--method hmp cliff-lhmp cvm --horizons {' '.join(str(h) for h in horizons)} "
            f"--set windows.future_steps={max(horizons) if horizons else 12}"
            for part in PREDICT_SPLITS.values()
        ),
        f"egonemo demo --out {out}" + (" --quick" if cfg.quick else ""),
    ]
    rep.code("\n".join(commands))
    rep.heading("Resolved configs")
    for path in sorted(cfg_dir.glob("*.yaml")):
        rep.paragraph(f"`{path.name}`")
        rep.code(path.read_text())
    rep.paragraph(f"Demo settings: `{config_to_yaml(cfg).strip()}`".replace("\n", ", "))
    return rep.write(out)
