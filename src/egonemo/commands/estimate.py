"""``egonemo estimate``: one LiDAR scan → its map of dynamics, as CLiFF CSV, npz or JSON.

The map is exported on a square grid of positions centred on the sensor: by default the
central 10 m × 10 m at 0.5 m (400 positions; ``--set region_m=20`` for the model's whole
20 m crop, ``--set step_m=0.2`` for its cells). :data:`OUTPUT_HELP` lists every column
(also in ``egonemo estimate --help`` and docs/outputs.md). The output's format follows from its
suffix (``.csv``, ``.npz``, ``.json``; ``--format`` overrides), and the output path is checked
(:func:`egonemo.outputs.check_output`) before the model is loaded, so a path that cannot be
written costs nothing and a read-only file is never replaced.
"""

from __future__ import annotations

import argparse
import io
from dataclasses import dataclass
from typing import Any

import numpy as np

from egonemo.commands._common import (
    add_checkpoint_argument,
    add_config_arguments,
    add_rotations_argument,
    add_scan_arguments,
    load_estimator,
    resolve_config,
    scan_from_args,
)
from egonemo.errors import EgonemoError

CLIFF_HEADER = "x,y,theta,rho,c_tt,c_tr,c_rt,c_rr,w,motion_ratio,observation_ratio"

OUTPUT_HELP = """\
outputs (docs/outputs.md):
  positions: a square of region_m x region_m metres around the sensor at step_m spacing
  (default: the central 10 m at 0.5 m, 400 positions; the model covers 20 m), x forward and
  y left in the scan's base frame, metres; one row per position and mixture component.
  .csv: CLiFF-map rows, angle first as MATLAB CLiFF-map writes them:
    x, y               position (m, base frame)
    theta              mean heading (rad in [0, 2pi), counter-clockwise from +x)
    rho                mean speed (m/s)
    c_tt, c_tr, c_rt, c_rr
                       covariance of (heading, speed): rad^2, rad m/s, rad m/s, (m/s)^2
    w                  weight of the component at that position (they sum to 1)
    motion_ratio       1 (every position is modelled as moving)
    observation_ratio  the predicted frequency score in [0, 1] of people walking there
                       (1 for a model without a frequency head)
  .npz / .json: the same as arrays: xy (M, 2), weights (M, K), mean_speed_mps (M, K),
    mean_heading_rad (M, K), cov (M, K, 2, 2) over (speed, heading) -- speed first --,
    frequency (M,), frequency_map (100, 100) on the 0.2 m grid of the 20 m crop indexed
    [iy, ix] (cell centre x = -10 + (ix + 0.5) 0.2, y = -10 + (iy + 0.5) 0.2), and the
    model's config.
"""


@dataclass(frozen=True)
class EstimateConfig:
    """Settings of ``egonemo estimate``."""

    device: str = "auto"
    """Where the model runs: ``auto`` (CUDA if available), ``cpu``, ``cuda``, ``cuda:1``…"""
    region_m: float = 10.0
    """Side of the exported square of positions, centred on the sensor, metres (at most the
    model's crop, 20 m: outside it a map only repeats its border)."""
    step_m: float = 0.5
    """Spacing of the exported positions (they are the centres of step_m cells), metres."""
    format: str | None = None
    """``csv`` (CLiFF-map rows), ``npz`` or ``json`` (arrays); null: from the output's suffix."""
    rotations: int = 1
    """Test-time turns of the scan whose maps are averaged (1: the paper's single reading;
    docs/model.md, "Test-time rotations"). The exported mixtures then have rotations × K
    components."""

    def __post_init__(self) -> None:
        from egonemo.model.ensemble import rotation_angles

        rotation_angles(self.rotations)  # an integer >= 1, or ValueError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "estimate",
        help="predict the map of dynamics of one LiDAR scan",
        description="Predict the map of dynamics of one LiDAR scan and write it at a square of "
        "positions around the sensor.",
        epilog=OUTPUT_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_checkpoint_argument(parser)
    # Neither group is required by argparse, so that --print-config needs nothing else; run()
    # asks for them.
    source = parser.add_mutually_exclusive_group()
    add_scan_arguments(source, parser)
    source.add_argument("--data", metavar="D", help="a dataset root (with --seq and --frame)")
    parser.add_argument("--seq", metavar="S", help="sequence name within --data")
    parser.add_argument("--frame", metavar="F", type=int, help="frame index within --seq")
    parser.add_argument(
        "--out", metavar="FILE", help="output file: .csv (CLiFF-map rows), .npz or .json"
    )
    parser.add_argument(
        "--format", choices=("csv", "npz", "json"), help="override the format the suffix names"
    )
    parser.add_argument("--device", help="auto, cpu, cuda, …")
    add_rotations_argument(parser, default=None)
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def check_points_in_crop(points: np.ndarray, source: str) -> None:
    """Raise :class:`~egonemo.errors.DataError` for a scan ``(N, 3|4)`` that the estimator
    would refuse (:func:`egonemo.data.scan_checks.check_points`: empty, transposed, no valid
    point, centimetres or millimetres, none in the crop), before the model is loaded.

    Without a point in the crop the model sees an empty grid and still predicts a
    plausible-looking map. The warnings (the floor's height) are left to the estimator, so
    they are given once.
    """
    from egonemo.data.scan_checks import check_points

    check_points(points, source, warn=False)


def export_grid(region_m: float, step_m: float) -> np.ndarray:
    """``(M, 2)`` centres of the ``step_m`` cells of the square ``region_m`` around the sensor."""
    n = round(region_m / step_m)
    if n < 1 or abs(n * step_m - region_m) > 1e-9:
        raise EgonemoError(f"region_m={region_m} must be a positive multiple of step_m={step_m}")
    c = -0.5 * region_m + (np.arange(n) + 0.5) * step_m
    xx, yy = np.meshgrid(c, c, indexing="xy")
    return np.column_stack([xx.ravel(), yy.ravel()])


def run(args: argparse.Namespace) -> int:
    from egonemo.config import atomic_write_bytes
    from egonemo.data.grid import CROP_SIZE_M
    from egonemo.outputs import MAP_FORMATS, check_output, format_of

    cfg = resolve_config(EstimateConfig, args, flags=("device", "format", "rotations"))
    if args.scan is None and args.data is None:
        raise EgonemoError("give the scan: --scan FILE, or --data D --seq S --frame F")
    if args.out is None:
        raise EgonemoError("give the output file: --out FILE (.csv, .npz or .json)")
    out = check_output(args.out)
    fmt = format_of(out, MAP_FORMATS, cfg.format)
    xy = export_grid(cfg.region_m, cfg.step_m)
    points, source = scan_from_args(args)
    check_points_in_crop(points, source)
    estimator = load_estimator(args.checkpoint, cfg.device, cfg.rotations)
    extent = estimator.config.model.grid.extent_m
    if cfg.region_m > extent + 1e-9:
        raise EgonemoError(
            f"region_m={cfg.region_m:g}: the model maps the {extent:g} m x {extent:g} m around "
            f"the sensor (the paper's {CROP_SIZE_M:g} m crop); outside it a map only repeats "
            f"its border: give at most region_m={extent:g}"
        )
    field = estimator.estimate(points)
    mix = field.query(xy)
    has_freq = estimator.model.frequency_head is not None
    freq = field.frequency(xy) if has_freq else np.ones(len(xy))
    atomic_write_bytes(out, encode(fmt, mix, xy, freq, field, estimator, has_freq))
    k = estimator.model.num_components
    turns = f" ({cfg.rotations} rotations x {k})" if cfg.rotations > 1 else ""
    print(
        f"wrote {out} ({fmt}): {len(xy)} positions x K={mix.num_components} components{turns} "
        f"({len(points)} points in, device {estimator.device})"
    )
    return 0


def encode(
    fmt: str, mix: Any, xy: np.ndarray, freq: np.ndarray, field: Any, estimator: Any, has_freq: bool
) -> bytes:
    """The bytes of the map in ``fmt`` (``csv``, ``npz`` or ``json``; see :data:`OUTPUT_HELP`)."""
    import json

    from egonemo.config import config_to_dict, config_to_yaml

    buffer = io.BytesIO()
    if fmt == "csv":
        rows = mix.to_cliff_rows(xy, motion_ratio=1.0, observation_ratio=freq)
        np.savetxt(buffer, rows, delimiter=",", header=CLIFF_HEADER, comments="", fmt="%.6g")
        return buffer.getvalue()
    arrays = mix.to_numpy()
    frequency_map = field.frequency_map().cpu().numpy() if has_freq else np.zeros((0, 0))
    if fmt == "npz":
        np.savez_compressed(
            buffer,
            xy=xy,
            weights=arrays.weights,
            mean_speed_mps=arrays.mean_speed_mps,
            mean_heading_rad=arrays.mean_heading_rad,
            cov=arrays.cov,
            frequency=freq,
            frequency_map=frequency_map,
            model_config=np.array(config_to_yaml(estimator.config)),
        )
        return buffer.getvalue()
    doc = {
        "format": "egonemo-map-of-dynamics",
        "version": 1,
        "units": {
            "xy": "m, base frame (x forward, y left)",
            "mean_speed_mps": "m/s",
            "mean_heading_rad": "rad in [0, 2pi), counter-clockwise from +x",
            "cov": "(speed, heading) covariance: (m/s)^2, m/s rad, rad^2",
            "frequency": "frequency score in [0, 1]",
            "frequency_map": "0.2 m cells of the 20 m crop, indexed [iy, ix]",
        },
        "xy": xy.tolist(),
        "weights": arrays.weights.tolist(),
        "mean_speed_mps": arrays.mean_speed_mps.tolist(),
        "mean_heading_rad": arrays.mean_heading_rad.tolist(),
        "cov": arrays.cov.tolist(),
        "frequency": np.asarray(freq, dtype=float).tolist(),
        "frequency_map": frequency_map.astype(float).tolist(),
        "model_config": config_to_dict(estimator.config),
    }
    return json.dumps(doc).encode()
