"""``egonemo estimate``: one LiDAR scan → its map of dynamics, written as CLiFF CSV or npz.

The map is exported on a square grid of positions centred on the sensor (the central 10 m
with 0.5 m steps by default). CSV rows are CLiFF-map's columns (``x, y, θ, ρ, c_θθ, c_θρ,
c_ρθ, c_ρρ, w, motion_ratio, observation_ratio``; angle-first covariance), one per component
and position, with the predicted frequency score as ``observation_ratio`` (1 for a model
without a frequency head) and ``motion_ratio`` 1. The npz holds the same mixtures as arrays.
"""

from __future__ import annotations

import argparse
import io
from dataclasses import dataclass
from pathlib import Path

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


@dataclass(frozen=True)
class EstimateConfig:
    """Settings of ``egonemo estimate``."""

    device: str = "auto"
    """Where the model runs: ``auto`` (CUDA if available), ``cpu``, ``cuda``, ``cuda:1``…"""
    region_m: float = 10.0
    """Side of the exported square of positions, centred on the sensor, metres."""
    step_m: float = 0.5
    """Spacing of the exported positions (they are the centres of step_m cells), metres."""
    format: str = "csv"
    """``csv`` (CLiFF-map rows) or ``npz`` (arrays)."""
    rotations: int = 1
    """Test-time turns of the scan whose maps are averaged (1: the paper's single reading;
    docs/model.md, "Test-time rotations"). The exported mixtures then have rotations × K
    components."""

    def __post_init__(self) -> None:
        from egonemo.model.ensemble import rotation_angles

        rotation_angles(self.rotations)  # an integer >= 1, or ValueError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("estimate", help="predict the map of dynamics of one LiDAR scan")
    add_checkpoint_argument(parser)
    source = parser.add_mutually_exclusive_group(required=True)
    add_scan_arguments(source, parser)
    source.add_argument("--data", metavar="D", help="a dataset root (with --seq and --frame)")
    parser.add_argument("--seq", metavar="S", help="sequence name within --data")
    parser.add_argument("--frame", metavar="F", type=int, help="frame index within --seq")
    parser.add_argument("--out", required=True, metavar="FILE", help="output file")
    parser.add_argument("--format", choices=("csv", "npz"), help="output format (default csv)")
    parser.add_argument("--device", help="auto, cpu, cuda, …")
    add_rotations_argument(parser, default=None)
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def check_points_in_crop(points: np.ndarray, source: str) -> None:
    """Raise :class:`EgonemoError` unless some finite points ``(N, 3+)`` lie inside the crop.

    Without one the model sees an empty grid and still predicts a plausible-looking map.
    """
    from egonemo.data.grid import CROP_HALF_M, in_crop

    finite = points[np.isfinite(points[:, :3]).all(axis=1)]
    if len(finite) == 0:
        raise EgonemoError(f"{source} holds no finite point; expected x, y, z in the base frame")
    inside = int(in_crop(finite).sum())
    if inside == 0:
        lo, hi = finite[:, :2].min(axis=0), finite[:, :2].max(axis=0)
        raise EgonemoError(
            f"{source}: none of its {len(finite)} points lies in the crop |x|, |y| < "
            f"{CROP_HALF_M:g} m around the sensor (x in [{lo[0]:.1f}, {hi[0]:.1f}] m, y in "
            f"[{lo[1]:.1f}, {hi[1]:.1f}] m); is it in the robot's base frame?"
        )


def export_grid(region_m: float, step_m: float) -> np.ndarray:
    """``(M, 2)`` centres of the ``step_m`` cells of the square ``region_m`` around the sensor."""
    n = round(region_m / step_m)
    if n < 1 or abs(n * step_m - region_m) > 1e-9:
        raise EgonemoError(f"region_m={region_m} must be a positive multiple of step_m={step_m}")
    c = -0.5 * region_m + (np.arange(n) + 0.5) * step_m
    xx, yy = np.meshgrid(c, c, indexing="xy")
    return np.column_stack([xx.ravel(), yy.ravel()])


def run(args: argparse.Namespace) -> int:
    from egonemo.config import atomic_write_bytes, config_to_yaml

    cfg = resolve_config(EstimateConfig, args, flags=("device", "format", "rotations"))
    if cfg.format not in ("csv", "npz"):
        raise EgonemoError(f"format must be csv or npz, got {cfg.format!r}")
    points, source = scan_from_args(args)
    check_points_in_crop(points, source)
    estimator = load_estimator(args.checkpoint, cfg.device, cfg.rotations)
    field = estimator.estimate(points)
    xy = export_grid(cfg.region_m, cfg.step_m)
    mix = field.query(xy)
    has_freq = estimator.model.frequency_head is not None
    freq = field.frequency(xy) if has_freq else np.ones(len(xy))
    out = Path(args.out)
    buffer = io.BytesIO()
    if cfg.format == "csv":
        rows = mix.to_cliff_rows(xy, motion_ratio=1.0, observation_ratio=freq)
        np.savetxt(buffer, rows, delimiter=",", header=CLIFF_HEADER, comments="", fmt="%.6g")
    else:
        arrays = mix.to_numpy()
        np.savez_compressed(
            buffer,
            xy=xy,
            weights=arrays.weights,
            mean_speed_mps=arrays.mean_speed_mps,
            mean_heading_rad=arrays.mean_heading_rad,
            cov=arrays.cov,
            frequency=freq,
            frequency_map=field.frequency_map().cpu().numpy() if has_freq else np.zeros((0, 0)),
            model_config=np.array(config_to_yaml(estimator.config)),
        )
    atomic_write_bytes(out, buffer.getvalue())
    k = estimator.model.num_components
    turns = f" ({cfg.rotations} rotations x {k})" if cfg.rotations > 1 else ""
    print(
        f"wrote {out}: {len(xy)} positions x K={mix.num_components} components{turns} "
        f"({len(points)} points in, device {estimator.device})"
    )
    return 0
