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

from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch
from scipy.spatial import cKDTree

from egonemo.errors import DataError
from egonemo.field import mixture_log_prob
from egonemo.mixture import SWGMM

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
        return mixture_log_prob(self.query(xy), speed, heading, heading_std_rad)


def read_cliff_rows(path: Path) -> np.ndarray:
    """CLiFF-map rows ``(N, ≥9)`` in the MATLAB layout from either CSV layout."""
    path = Path(path)
    try:
        first = path.read_text().split("\n", 1)[0]
    except OSError as err:
        raise DataError(f"cannot read CLiFF-map {path}: {err.strerror}") from err
    names = [n.strip().lower() for n in first.split(",")]
    try:
        [float(n) for n in names]
        header = False
    except ValueError:
        header = True
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=int(header), ndmin=2)
    except ValueError as err:
        raise DataError(f"CLiFF-map {path}: expected comma-separated numbers ({err})") from err
    if header and all(n in names for n in NEMO_COLUMNS):
        col = {n: names.index(n) for n in NEMO_COLUMNS}
        var_s, var_a = table[:, col["var_speed"]], table[:, col["var_motion_angle"]]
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
    return table


def load_cliff_map(path: str | Path, radius_m: float = 1.0) -> CliffMap:
    """A CLiFF-map CSV as a MoDField with nearest-location lookup within ``radius_m``."""
    rows = read_cliff_rows(Path(path))
    if len(rows) == 0:
        raise DataError(f"CLiFF-map {path} has no rows")
    locations, mixtures = SWGMM.from_cliff_rows(rows)
    return CliffMap(locations, mixtures, radius_m)
