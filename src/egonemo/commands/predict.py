"""``egonemo predict``: trajectory prediction on a map of dynamics, scored by ADE/FDE.

Tracks are resampled to 3 fps and cut into windows (up to 7 observed steps, the future up to
the largest horizon); each method predicts every window on the map and the errors at each
horizon are printed as a table and written as CSV (``--out``). Where the maps come from:

- ``--cliff-map FILE`` with ``--tracks FILE.csv``: one CLiFF-map CSV for every window, and
  tracks as CSV with a header ``t_s,track_id,x,y`` in the map's frame;
- ``--checkpoint C --data D --split S``: EgoNeMo's estimate from the scan nearest to each
  window's last observed step, on the tracks of the split's sequences (see
  :mod:`egonemo.predict.on_dataset`); ``--cliff-map FILE --data D --split S`` predicts those
  tracks on one CLiFF-map instead (its frame must be the sequences' world frame).
"""

from __future__ import annotations

import argparse
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from egonemo.commands._common import (
    add_config_arguments,
    add_rotations_argument,
    load_estimator,
    resolve_config,
)
from egonemo.config import ConfigError
from egonemo.errors import DataError, EgonemoError
from egonemo.model.bev import Padding
from egonemo.model.ensemble import rotation_angles
from egonemo.predict.evaluate import METHODS, MethodConfig
from egonemo.predict.tracks import WindowConfig

if TYPE_CHECKING:
    import numpy as np

    from egonemo.field import MoDField


@dataclass(frozen=True)
class PredictConfig:
    """Settings of ``egonemo predict``."""

    methods: tuple[str, ...] = ("hmp",)
    """Predictors to run: hmp (EgoNeMo-HMP), cliff-lhmp, cvm (constant velocity)."""
    horizons: tuple[int, ...] = (12, 18, 24, 48, 96)
    """Horizons (steps of 1/fps) at which ADE and FDE are reported."""
    cliff_radius_m: float = 1.0
    """Support radius of a CLiFF-map: the nearest location within it answers a query."""
    padding: Padding = "border"
    """What an EgoNeMo map answers outside its 20 m crop (read with
    ``method.hmp.outside_crop=query``): ``border``, the crop's border features, or ``zeros``,
    zero features as the paper's model reads beyond its crop."""
    rotations: int = 1
    """Test-time turns of each scan whose EgoNeMo maps are averaged (1: the paper's single
    reading; docs/model.md, "Test-time rotations")."""
    windows: WindowConfig = field(default_factory=WindowConfig)
    """How tracks become evaluation windows."""
    method: MethodConfig = field(default_factory=MethodConfig)
    """The predictors' parameters (k, CLiFF-LHMP samples, each method's own settings)."""

    def __post_init__(self) -> None:
        if self.padding not in ("border", "zeros"):
            raise ConfigError(f"padding={self.padding!r}: expected border or zeros")
        rotation_angles(self.rotations)  # an integer >= 1, or ValueError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "predict", help="predict trajectories on a map of dynamics and report ADE/FDE"
    )
    source = parser.add_argument_group("maps and tracks")
    source.add_argument("--cliff-map", type=Path, metavar="FILE", help="CLiFF-map CSV")
    source.add_argument(
        "--tracks", type=Path, metavar="FILE", help="tracks CSV: t_s,track_id,x,y (map frame)"
    )
    source.add_argument(
        "--checkpoint",
        help="EgoNeMo checkpoint (maps per scan), or pretrained:NAME; with --data and no "
        "--cliff-map, the pretrained egonemo-synth is the default",
    )
    source.add_argument("--data", type=Path, help="dataset root (JRDB layout) with the tracks")
    source.add_argument(
        "--split",
        default="unknown",
        help="known, unknown (both parts), unknown-families (held-out families), "
        "unknown-locations (new places of trained families) or train; default unknown",
    )
    parser.add_argument(
        "--method", dest="methods", nargs="+", choices=METHODS, help="predictors to run"
    )
    parser.add_argument("--horizons", nargs="+", type=int, metavar="T", help="horizons in steps")
    parser.add_argument(
        "--k", dest="method_k", type=int, metavar="K", help="outputs per pedestrian"
    )
    parser.add_argument("--out", type=Path, metavar="CSV", help="write the table as CSV here")
    add_rotations_argument(parser, default=None)
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from egonemo.predict.evaluate import evaluate, format_table, write_csv
    from egonemo.predict.tracks import make_windows

    if args.data is None and (args.cliff_map is None or args.tracks is None):
        raise EgonemoError(
            "give tracks and a map: --checkpoint C --data D [--split unknown], "
            "or --cliff-map FILE with --tracks FILE.csv or --data D"
        )
    if args.checkpoint is not None and args.data is None:
        raise EgonemoError("--checkpoint needs --data D: the scans and tracks to predict on")
    cfg = resolve_config(
        PredictConfig, args, flags=("methods", "horizons", "method.k", "rotations")
    )
    for name in cfg.methods:
        if name not in METHODS:
            raise EgonemoError(f"methods: unknown {name!r}; expected some of {METHODS}")
    if max(cfg.horizons) > cfg.windows.future_steps:
        raise EgonemoError(
            f"horizon {max(cfg.horizons)} exceeds windows.future_steps="
            f"{cfg.windows.future_steps}; raise it with --set windows.future_steps=N"
        )

    if args.data is not None:
        return run_on_dataset(args, cfg)
    t_s, track_id, x, y = read_tracks_csv(args.tracks)
    field_ = load_cliff_field(args.cliff_map, cfg.cliff_radius_m)
    windows, counts = make_windows(t_s, track_id, x, y, cfg.windows)
    print(
        f"{counts.tracks} tracks ({counts.segments} gap-free segments) -> {counts.windows} "
        f"windows; {counts.tracks_too_short} tracks too short for a window; "
        f"{counts.windows_short_future} windows with a future shorter than "
        f"{cfg.windows.future_steps} steps"
    )
    if counts.windows == 0:
        raise DataError(f"{args.tracks}: no track is long enough for one evaluation window")
    dt_s = 1.0 / cfg.windows.fps
    results = [
        evaluate(windows, lambda _t: field_, name, cfg.horizons, dt_s, cfg.method)
        for name in cfg.methods
    ]
    print(format_table(results))
    if args.out is not None:
        write_csv(args.out, results)
        print(f"wrote {args.out}")
    return 0


SPLIT_NAMES = {
    "known": "test_known",
    "unknown": "test_unknown",
    "unknown-families": "test_unknown_families",
    "unknown-locations": "test_unknown_locations",
}


def run_on_dataset(args: argparse.Namespace, cfg: PredictConfig) -> int:
    """``--data D --split S`` with ``--checkpoint`` (a map per scan) or ``--cliff-map``."""
    from egonemo.predict.evaluate import format_table, write_csv
    from egonemo.predict.on_dataset import open_split, predict_on_sequences

    needs_map = any(m != "cvm" for m in cfg.methods)
    split = SPLIT_NAMES.get(args.split, args.split)
    sequences = open_split(args.data, split)
    field_of_scan = None
    fixed = None
    if args.checkpoint is not None or (needs_map and args.cliff_map is None):
        estimator = load_estimator(args.checkpoint, "auto", cfg.rotations)
        field_of_scan = functools.partial(estimator.estimate, padding=cfg.padding)
    elif args.cliff_map is not None:
        fixed = load_cliff_field(args.cliff_map, cfg.cliff_radius_m)
    results, pooled = predict_on_sequences(
        sequences, cfg.methods, cfg.horizons, field_of_scan, fixed, cfg.windows, cfg.method
    )
    tracks = sum(c.tracks for c in pooled.counts)
    short = sum(c.tracks_too_short for c in pooled.counts)
    print(
        f"{len(sequences)} sequences of split {split}: {tracks} tracks -> "
        f"{len(pooled.windows.track_id)} windows predicted; {short} tracks too short for a "
        f"window; {pooled.outside_map} windows start outside their map (not predicted)"
    )
    print(format_table(results))
    if args.out is not None:
        write_csv(args.out, results)
        print(f"wrote {args.out}")
    return 0


def read_tracks_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Columns ``t_s, track_id, x, y`` of a CSV with a header row, as arrays."""
    import numpy as np

    try:
        table = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    except OSError as err:
        raise DataError(f"cannot read tracks file {path}: {err}") from err
    except ValueError as err:
        raise DataError(f"tracks file {path} is not a CSV with a header row: {err}") from err
    names = table.dtype.names or ()
    missing = [c for c in ("t_s", "track_id", "x", "y") if c not in names]
    if missing:
        raise DataError(
            f"tracks file {path}: missing column(s) {missing}; expected a header "
            f"t_s,track_id,x,y (found {list(names)})"
        )
    table = np.atleast_1d(table)
    if len(table) == 0:
        raise DataError(f"tracks file {path} has a header but no rows")
    columns = {}
    for c in ("t_s", "x", "y"):
        try:
            columns[c] = np.asarray(table[c], dtype=float)
        except ValueError as err:
            raise DataError(f"tracks file {path}: column {c} is not numeric ({err})") from err
        bad = np.flatnonzero(~np.isfinite(columns[c]))
        if len(bad):  # row 1 is the header, so data row i is line i + 2
            raise DataError(
                f"tracks file {path}: column {c} is empty, NaN or infinite on line {bad[0] + 2}"
                + (f" (and {len(bad) - 1} more)" if len(bad) > 1 else "")
            )
    return columns["t_s"], np.asarray(table["track_id"]), columns["x"], columns["y"]


def load_cliff_field(path: Path, radius_m: float) -> MoDField:
    """``egonemo.load_cliff_map`` (from the dataset readers), with an actionable error."""
    import egonemo

    loader = getattr(egonemo, "load_cliff_map", None)
    if loader is None:
        raise EgonemoError(
            "egonemo.load_cliff_map is not available in this build (it comes with the dataset "
            "readers); --cliff-map needs it"
        )
    field_: MoDField = loader(path, radius_m=radius_m)
    return field_
