"""``egonemo plot <what>``: pictures. Each kind of plot is a sub-subcommand in ``PLOTS``.

Every kind takes ``--config``, ``--set KEY=VALUE`` and ``--print-config`` on its settings (a
frozen dataclass below; its flags are shortcuts for its keys), and checks its ``--out`` (a
writable ``.png``, ``.pdf`` or ``.svg``, :mod:`egonemo.outputs`) before it reads data or runs
a model.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from egonemo.commands._common import (
    add_checkpoint_argument,
    add_config_arguments,
    add_rotations_argument,
    add_scan_arguments,
    load_estimator,
    resolve_config,
    scan_from_args,
)
from egonemo.config import check_number


@dataclass(frozen=True)
class FigureConfig:
    """Settings of ``egonemo plot scene`` and ``egonemo plot training``."""

    dpi: int = 150
    """Resolution of a .png, dots per inch (a .pdf or .svg is drawn as vectors)."""

    def __post_init__(self) -> None:
        check_number("dpi", self.dpi, at_least=1)


@dataclass(frozen=True)
class PlotConfig:
    """Settings of the plots of one scan (``egonemo plot motion-map``, ``frequency``,
    ``lidar``, ``visibility``, ``nll``, ``flow``)."""

    device: str = "auto"
    """Where the model runs: ``auto`` (CUDA if available), ``cpu``, ``cuda``, ``cuda:1``…"""
    cell_m: float = 1.0
    """Spacing of the motion map's arrows and of the flow's cells, metres."""
    rotations: int = 1
    """Test-time turns of the scan whose maps are averaged (1: the paper's single reading;
    docs/model.md, "Test-time rotations")."""
    min_weight: float = 0.05
    """Mixture components at or below this weight get no arrow."""
    min_frequency: float = 0.05
    """Frequency score below which the motion map draws no arrow: the model says nobody walks
    there (:data:`egonemo.plots.MIN_FREQUENCY`). A model without a frequency head leaves the
    cells its scan did not see empty instead."""
    max_scan_points: int = 20_000
    """Most scan points drawn under the motion map's arrows, a random subset of those 0.3–2 m
    above the floor (:data:`egonemo.plots.MAX_SCAN_POINTS`); 0 draws no scan."""
    dpi: int = 150
    """Resolution of a .png, dots per inch (a .pdf or .svg is drawn as vectors)."""

    def __post_init__(self) -> None:
        from egonemo.model.ensemble import rotation_angles

        rotation_angles(self.rotations)  # an integer >= 1, or ValueError
        check_number("cell_m", self.cell_m, above=0.0)
        check_number("min_weight", self.min_weight, at_least=0.0, below=1.0)
        check_number("min_frequency", self.min_frequency, at_least=0.0, at_most=1.0)
        check_number("max_scan_points", self.max_scan_points, at_least=0)
        check_number("dpi", self.dpi, at_least=1)


@dataclass(frozen=True)
class PredictionsPlotConfig:
    """Settings of ``egonemo plot predictions``."""

    device: str = "auto"
    """Where the model runs: ``auto`` (CUDA if available), ``cpu``, ``cuda``, ``cuda:1``…"""
    horizon: int = 12
    """Steps of 1/3 s to predict."""
    max_pedestrians: int = 6
    """Most pedestrians of the busiest scene drawn."""
    dpi: int = 150
    """Resolution of a .png, dots per inch (a .pdf or .svg is drawn as vectors)."""

    def __post_init__(self) -> None:
        check_number("horizon", self.horizon, at_least=1)
        check_number("max_pedestrians", self.max_pedestrians, at_least=1)
        check_number("dpi", self.dpi, at_least=1)


def _output(args: argparse.Namespace) -> tuple[Path, str]:
    """``--out`` and its format, checked before any work (:mod:`egonemo.outputs`)."""
    from egonemo.outputs import PLOT_FORMATS, check_output, format_of

    out = Path(args.out)
    fmt = format_of(out, PLOT_FORMATS)
    return check_output(out), fmt


def _register_scene(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "scene", help="bird's-eye view of a simulated scene: layout, tracks, one scan"
    )
    parser.add_argument("dataset", help="folder written by egonemo simulate")
    parser.add_argument("sequence", help="sequence name (see splits.yaml)")
    parser.add_argument(
        "--frame",
        type=int,
        default=0,
        help="frame to show; the nearest frame with a point cloud is used",
    )
    parser.add_argument("--out", default="scene.png", help="image file: .png, .pdf or .svg")
    add_config_arguments(parser)
    parser.set_defaults(run=_run_scene)


def _run_scene(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from egonemo.errors import EgonemoError
    from egonemo.sim.plot import draw_scene, read_scan_scene
    from egonemo.sim.writer import load_ground_truth

    cfg = resolve_config(FigureConfig, args)
    out, fmt = _output(args)
    dataset = Path(args.dataset)
    gt = load_ground_truth(dataset, args.sequence)
    n_frames = gt.robot_xy_yaw.shape[0]
    if not 0 <= args.frame < n_frames:
        raise EgonemoError(f"--frame {args.frame}: the sequence has frames 0..{n_frames - 1}")
    frame = int(gt.lidar_frames[np.argmin(np.abs(gt.lidar_frames - args.frame))])
    if frame != args.frame:
        print(f"frame {args.frame} has no point cloud; showing frame {frame}")
    points = read_scan_scene(dataset, gt, frame)
    span = gt.region_xy.max(axis=0) - gt.region_xy.min(axis=0) + 8.0
    fig, ax = plt.subplots(figsize=(12, float(np.clip(10 * span[1] / span[0] + 2.0, 4.5, 11))))
    draw_scene(ax, gt, frame, points)
    _save(fig, out, fmt, cfg.dpi)
    return 0


SCAN_PLOTS = {
    "motion-map": "velocity modes as arrows over the scan (opacity = weight x frequency score "
    "relative to its highest, length = speed, hue = heading)",
    "frequency": "the predicted frequency score map",
    "lidar": "the scan from above, coloured by height",
    "visibility": "the visibility mask of the scan",
    "nll": "per-cell NLL of the sequence's motion samples under the predicted map",
    "flow": "the observed flow: per-cell mean velocity of the sequence's motion samples",
}
"""Plots of one scan: name -> help. Those needing a map take --checkpoint."""

_NEEDS_MAP = {"motion-map", "frequency", "nll"}


def _register_scan_plot(name: str, help_text: str) -> Callable[..., None]:
    def add(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
        parser = sub.add_parser(name, help=help_text)
        if name in _NEEDS_MAP:
            add_checkpoint_argument(parser)
        source = parser.add_mutually_exclusive_group(required=True)
        if name not in ("nll", "flow"):
            add_scan_arguments(source, parser)
        source.add_argument("--data", help="dataset root (with --seq and --frame)")
        parser.add_argument("--seq", help="sequence name within --data")
        parser.add_argument("--frame", type=int, help="frame with a point cloud")
        parser.add_argument(
            "--cell-m", type=float, help="arrow/cell spacing, m (config key cell_m; default 1)"
        )
        parser.add_argument("--device", help="auto, cpu, cuda (default auto)")
        if name in _NEEDS_MAP:
            add_rotations_argument(parser, default=None)
        parser.add_argument("--out", default=f"{name}.png", help="image file: .png, .pdf or .svg")
        add_config_arguments(parser)
        parser.set_defaults(run=_run_scan_plot, plot=name)

    return add


def _run_scan_plot(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from egonemo import plots
    from egonemo.data.visibility import visibility_mask
    from egonemo.geometry import invert, transform_headings, transform_points

    cfg = resolve_config(PlotConfig, args, flags=("cell_m", "device", "rotations"))
    out, fmt = _output(args)
    samples_xy = samples_speed = samples_heading = None
    points, _ = scan_from_args(args)
    if args.data is not None:
        from egonemo.datasets import scan_of_frame

        seq, i = scan_of_frame(args.data, args.seq, args.frame)
        s = seq.motion_samples()
        base_T_world = invert(seq.world_T_base[i])
        samples_xy = transform_points(base_T_world, np.column_stack([s["x"], s["y"]]))
        samples_speed = np.asarray(s["speed_mps"])
        samples_heading = transform_headings(base_T_world, np.asarray(s["heading_rad"]))
        title = f"{args.seq}, frame {args.frame}"
    else:
        title = Path(args.scan).name
    field = estimator = None
    if args.plot in _NEEDS_MAP:
        estimator = load_estimator(args.checkpoint, cfg.device, cfg.rotations)
        field = estimator.estimate(points)
    fig, ax = plt.subplots(figsize=(8, 7.5))
    if args.plot == "motion-map":
        assert field is not None and estimator is not None
        has_frequency = estimator.model.frequency_head is not None
        plots.plot_motion_map(
            ax,
            field,
            cell_m=cfg.cell_m,
            min_weight=cfg.min_weight,
            title=f"motion map: {title}",
            frequency=field.frequency_map().cpu().numpy() if has_frequency else None,
            visible=None if has_frequency else visibility_mask(points),
            points=points if cfg.max_scan_points > 0 else None,
            min_frequency=cfg.min_frequency,
            max_points=cfg.max_scan_points,
        )
        plots.add_colour_wheel(ax)
    elif args.plot == "frequency":
        assert field is not None
        freq = field.frequency_map().cpu().numpy()
        plots.plot_frequency_map(ax, freq, title=f"frequency: {title}")
    elif args.plot == "lidar":
        plots.plot_lidar_bev(ax, points, title=f"LiDAR: {title}")
    elif args.plot == "visibility":
        plots.plot_visibility(ax, visibility_mask(points), title=f"visibility: {title}")
    elif args.plot == "nll":
        assert field is not None and samples_xy is not None
        assert samples_speed is not None and samples_heading is not None
        nll = -field.log_prob(samples_xy, samples_speed, samples_heading)
        plots.plot_nll_map(ax, samples_xy, nll, title=f"NLL per cell: {title}")
    elif args.plot == "flow":
        assert samples_xy is not None
        assert samples_speed is not None and samples_heading is not None
        plots.plot_flow(ax, samples_xy, samples_speed, samples_heading, cell_m=cfg.cell_m,
                        title=f"observed flow: {title}")  # fmt: skip
    _save(fig, out, fmt, cfg.dpi)
    return 0


def _register_training(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("training", help="training loss and sanity NLL of runs")
    parser.add_argument("runs", nargs="+", help="run folders written by egonemo train")
    parser.add_argument("--out", default="training.png", help="image file: .png, .pdf or .svg")
    add_config_arguments(parser)
    parser.set_defaults(run=_run_training)


def _run_training(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from egonemo import plots

    cfg = resolve_config(FigureConfig, args)
    out, fmt = _output(args)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    plots.plot_training_curves(ax, {Path(r).name: Path(r) for r in args.runs})
    _save(fig, out, fmt, cfg.dpi)
    return 0


def _register_reliability(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "reliability", help="heading calibration of methods, from egonemo evaluate --out CSVs"
    )
    parser.add_argument("tables", nargs="+", metavar="CSV", help="written by egonemo evaluate")
    parser.add_argument("--split", help="only this split (default: every split)")
    parser.add_argument("--out", default="reliability.png", help="image file: .png, .pdf or .svg")
    add_config_arguments(parser)
    parser.set_defaults(run=_run_reliability)


def _run_reliability(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from egonemo import plots
    from egonemo.errors import EgonemoError
    from egonemo.evaluate import read_csv

    cfg = resolve_config(FigureConfig, args)
    out, fmt = _output(args)
    curves = [
        c for table in args.tables for c in plots.reliability_curves(read_csv(table), args.split)
    ]
    if not curves:
        raise EgonemoError(
            "no method with heading masses in "
            + ", ".join(args.tables)
            + (f" on split {args.split!r}" if args.split else "")
            + " (the floor has none; tables written before egonemo 0.3 have none)"
        )
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    plots.plot_reliability(ax, curves)
    _save(fig, out, fmt, cfg.dpi)
    return 0


def _register_predictions(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "predictions", help="predicted trajectories of a few pedestrians over the motion map"
    )
    parser.add_argument("--checkpoint", required=True, help="trained checkpoint")
    parser.add_argument("--data", required=True, help="dataset root")
    parser.add_argument("--seq", required=True, help="sequence name")
    parser.add_argument("--horizon", type=int, help="steps of 1/3 s to predict (default 12)")
    parser.add_argument("--max-pedestrians", type=int, help="most pedestrians drawn (default 6)")
    parser.add_argument("--device", help="auto, cpu, cuda (default auto)")
    parser.add_argument("--out", default="predictions.png", help="image file: .png, .pdf or .svg")
    add_config_arguments(parser)
    parser.set_defaults(run=_run_predictions)


def _run_predictions(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from egonemo.data.jrdb import load_sequence
    from egonemo.errors import EgonemoError
    from egonemo.model.estimator import MoDEstimator
    from egonemo.predict import predict_trajectories
    from egonemo.predict.on_dataset import SequenceMaps, in_map_frame, sequence_windows
    from egonemo.predict.plot import plot_predictions
    from egonemo.predict.tracks import WindowConfig, busiest_scene

    cfg = resolve_config(
        PredictionsPlotConfig, args, flags=("device", "horizon", "max_pedestrians")
    )
    out, fmt = _output(args)
    seq = load_sequence(Path(args.data), args.seq)
    windows, _ = sequence_windows(seq, WindowConfig(future_steps=cfg.horizon))
    idx = busiest_scene(windows, max_windows=cfg.max_pedestrians)
    if len(idx) == 0:
        raise EgonemoError(f"sequence {args.seq}: no track is long enough for a prediction")
    estimator = MoDEstimator.from_checkpoint(args.checkpoint, device=cfg.device)
    window_map = SequenceMaps(seq, estimator.estimate)(float(windows.t_now_s[idx[0]]))
    pose = window_map.map_T_tracks
    observed = in_map_frame(pose, windows.observed_xy[idx])
    future = in_map_frame(pose, windows.future_xy[idx])
    predicted = predict_trajectories(window_map.field, observed, 1 / 3, cfg.horizon, k=3)
    fig, ax = plt.subplots(figsize=(8, 8))
    plot_predictions(ax, window_map.field, observed, predicted, future, extent=(-10, 10, -10, 10))
    ax.set_title(f"EgoNeMo-HMP on {args.seq}")
    _save(fig, out, fmt, cfg.dpi)
    return 0


def _save(fig: Any, out: Path, fmt: str, dpi: int) -> None:
    """Render ``fig`` as ``fmt`` and write it to ``out`` in one rename (never half a file)."""
    import io

    import matplotlib.pyplot as plt

    from egonemo.config import atomic_write_bytes

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format=fmt, dpi=dpi)
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())
    print(f"wrote {out}")


#: Plot kinds: name -> function registering its sub-subcommand. Add new plots here.
PLOTS: dict[str, Callable[[argparse._SubParsersAction[argparse.ArgumentParser]], None]] = {
    "scene": _register_scene,
    **{name: _register_scan_plot(name, text) for name, text in SCAN_PLOTS.items()},
    "predictions": _register_predictions,
    "training": _register_training,
    "reliability": _register_reliability,
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("plot", help="draw pictures of datasets and results")
    kinds = parser.add_subparsers(dest="plot", required=True, metavar="PLOT")
    for add in PLOTS.values():
        add(kinds)
