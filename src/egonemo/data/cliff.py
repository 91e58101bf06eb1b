"""CLiFF-map CSV files as :class:`~egonemo.field.MoDField` objects.

Two layouts are read:

- the MATLAB CLiFF-map output (headerless, or with any header): ``x, y, θ, ρ, c_θθ, c_θρ, c_ρθ,
  c_ρρ, w[, motion_ratio, observation_ratio]``, covariance angle-first;
- NeMo-map's exported MoDs, recognised by their header ``x, y, mean_speed, mean_motion_angle,
  var_speed, var_motion_angle, coef, weight``; ``coef`` is taken as the speed-angle correlation
  coefficient.

One row per component; rows sharing (x, y) form one location's mixture. A query takes the
nearest location within ``radius_m`` (NeMo-map's evaluation uses 1 m for ATC); farther away the
field has no support: ``contains`` is False there and the density is 0 (log density -inf).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch
from scipy.spatial import cKDTree

from egonemo.data.trajectories import read_numeric_csv
from egonemo.errors import DataError
from egonemo.field import mixture_log_prob
from egonemo.mixture import SWGMM, check_query_shapes, cliff_component_problems

NEMO_COLUMNS = (
    "x",
    "y",
    "mean_speed",
    "mean_motion_angle",
    "var_speed",
    "var_motion_angle",
    "coef",
    "weight",
)


class CliffMap:
    """A CLiFF-map: mixtures at discrete locations, looked up by nearest location."""

    def __init__(self, locations_xy: np.ndarray, mixtures: SWGMM, radius_m: float = 1.0) -> None:
        if radius_m <= 0:
            raise ValueError("radius_m must be positive")
        self.locations_xy = np.asarray(locations_xy, dtype=float)
        self.radius_m = radius_m
        self.warnings: list[str] = []
        """Problems found while loading (dropped components), one line each."""
        self._tree = cKDTree(self.locations_xy)
        arr = mixtures.to_numpy()
        k = arr.weights.shape[-1]
        # One extra, empty location answers queries outside the radius.
        self._mix = SWGMM(
            np.vstack([arr.weights, np.zeros((1, k))]),
            np.vstack([arr.mean_speed_mps, np.zeros((1, k))]),
            np.vstack([arr.mean_heading_rad, np.zeros((1, k))]),
            np.concatenate([arr.cov, np.tile(np.eye(2), (1, k, 1, 1))]),
            validate=False,
        )

    def __len__(self) -> int:
        return len(self.locations_xy)

    def nearest(self, xy: npt.ArrayLike) -> np.ndarray:
        """``(M,)`` index of the nearest location within the radius, ``len(self)`` if none."""
        q = np.asarray(xy, dtype=float).reshape(-1, 2)
        dist, idx = self._tree.query(q, distance_upper_bound=self.radius_m)
        return np.where(np.isfinite(dist), idx, len(self)).astype(np.int64)

    def contains(self, xy: npt.ArrayLike) -> np.ndarray:
        return np.asarray(self.nearest(xy) < len(self))

    def query(self, xy: npt.ArrayLike) -> SWGMM:
        return self._mix[torch.as_tensor(self.nearest(xy))]

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        """Log density ``(M,)`` of velocities (m/s, rad) ``(M,)`` observed at ``xy (M, 2)``."""
        check_query_shapes(xy, speed, heading)
        return mixture_log_prob(self.query(xy), speed, heading, heading_std_rad)


MATLAB_COLUMNS = ("x", "y", "θ", "ρ", "c_θθ", "c_θρ", "c_ρθ", "c_ρρ", "w")
"""The columns of the MATLAB layout that are read (more, such as the ratios, are ignored)."""


def read_cliff_rows(path: Path) -> np.ndarray:
    """CLiFF-map rows ``(N, ≥9)`` in the MATLAB layout from either CSV layout.

    Raises :class:`DataError` naming the file for one that is not comma-separated numbers, has
    too few columns, or a NaN or infinite value (naming its line and column) in a column read.
    """
    path = Path(path)
    csv = read_numeric_csv(path, "CLiFF-map")
    names, table = csv.names or (), csv.values
    if len(table) == 0:
        raise DataError(f"CLiFF-map {path} has no rows")
    if csv.names is not None and all(n in names for n in NEMO_COLUMNS):
        col = {n: names.index(n) for n in NEMO_COLUMNS}
        if table.shape[1] < len(names):
            raise DataError(
                f"CLiFF-map {path}: the header names {len(names)} columns, the rows hold "
                f"{table.shape[1]}"
            )
        csv.check_finite(col, "CLiFF-map")
        var_s, var_a = table[:, col["var_speed"]], table[:, col["var_motion_angle"]]
        with np.errstate(over="ignore", invalid="ignore"):  # huge variances: dropped later
            cov = table[:, col["coef"]] * np.sqrt(np.clip(var_s * var_a, 0, None))
        return np.column_stack(
            [
                table[:, col["x"]],
                table[:, col["y"]],
                table[:, col["mean_motion_angle"]],
                table[:, col["mean_speed"]],
                var_a,
                cov,
                cov,
                var_s,
                table[:, col["weight"]],
            ]
        )
    if table.shape[1] < 9:
        raise DataError(
            f"CLiFF-map {path}: expected columns x, y, θ, ρ, c_θθ, c_θρ, c_ρθ, c_ρρ, w "
            f"(or the NeMo-map header {', '.join(NEMO_COLUMNS)}); found {table.shape[1]} columns"
        )
    csv.check_finite({n: i for i, n in enumerate(MATLAB_COLUMNS)}, "CLiFF-map")
    return table


def load_cliff_map(path: str | Path, radius_m: float = 1.0) -> CliffMap:
    """A CLiFF-map CSV as a MoDField with nearest-location lookup within ``radius_m``.

    Components that cannot be a Gaussian (a variance ≤ 0, a covariance that is not
    positive-definite, a weight ≤ 0) are dropped, as NeMo-map's evaluation does; how many and
    why is in the map's ``warnings`` and issued as a :class:`UserWarning`.
    """
    rows = read_cliff_rows(Path(path))
    problems = cliff_component_problems(rows)
    locations, mixtures = SWGMM.from_cliff_rows(rows)
    cliff = CliffMap(locations, mixtures, radius_m)
    dropped = problems != ""
    if dropped.any():
        reasons, counts = np.unique(problems[dropped], return_counts=True)
        empty = int((mixtures.to_numpy().weights.sum(-1) == 0).sum())
        message = (
            f"CLiFF-map {path}: dropped {int(dropped.sum())} of {len(rows)} components ("
            + ", ".join(f"{c} with {r}" for r, c in zip(reasons, counts, strict=True))
            + ")"
            + (f"; {empty} locations are left with none (log density -inf there)" if empty else "")
        )
        cliff.warnings.append(message)
        warnings.warn(message, UserWarning, stacklevel=2)
    return cliff
