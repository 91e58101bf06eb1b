"""Bayesian Floor Field (BFF), the on-site baseline: counts of walking directions per grid cell.

BFF (Verdoja et al., 2024) maps pedestrian dynamics as a discrete grid whose cells each hold a
distribution over ``D = 8`` directions (E, NE, N, NW, W, SW, S, SE: bin ``i`` is centred at
``i · 2π/D`` counter-clockwise from +x and spans ``±π/D``, half-open ``[c − π/D, c + π/D)``).
Each cell's distribution is the posterior mean of a Dirichlet whose parameters are a prior
scaled by a concentration ``α``, updated with the ``n_i`` observed headings of the cell that
fell in bin ``i`` (``N = Σ n_i``):

    p_i = (α · prior_i + n_i) / (α · Σ_j prior_j + N).

The prior is uniform (``1/D``) on-site, or a geometry prior per cell (BFF's network reads it
off an occupancy map; any array or function of the cell centres works here). A cell without
observations keeps its prior; positions outside the grid have the uniform distribution (what
BFF's evaluation gives a missing cell).

BFF has no speed model and scores itself by the mean probability of the observed heading's bin
(:meth:`BayesianFloorField.likelihood`). To set its NLL beside the SWGMM maps', the field is
also a proper density over (speed m/s, heading rad): the speed prior of
:class:`egonemo.yardsticks.SpeedFloor` (the floor's Gaussian over speed) times the
piecewise-constant heading density of the bin histogram, ``p_bin / (2π/D)``. Its log density
is the floor's plus ``log(D · p_bin)``, so it beats the floor exactly where its histogram puts
more than ``1/D`` on the observed bin. The paper's fixed-20° variant has no meaning for a
histogram; with ``heading_std_rad`` the field is scored as the moment-matched mixture of
:meth:`BayesianFloorField.query` with that heading std, like every SWGMM map.

The field lives in the frame of the samples it was fitted to (the world frame of a place);
view it from a scan with :class:`egonemo.yardsticks.BaseFrameView`. BFF* (the paper's
occupancy-input network with SWGMM outputs) is not here: it is the main model's
``--input occupancy`` presets (:mod:`egonemo.model.presets`).

Counting and the conjugate update are a few lines of numpy; BFF's own package pins old
dependencies (Pillow 9) and hard-codes its paths, so it is rewritten here rather than used.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from egonemo.config import ConfigError, check_number
from egonemo.field import mixture_log_prob
from egonemo.geometry import wrap_angle
from egonemo.mixture import SWGMM, check_query_shapes
from egonemo.yardsticks import MOVING_MIN_SPEED_MPS, SpeedFloor

#: A geometry prior: an array ``(rows, cols, D)`` over the grid's cells, or a function of cell
#: centres ``(M, 2)`` returning ``(M, D)``.
Prior = npt.ArrayLike | Callable[[np.ndarray], npt.ArrayLike]


@dataclass(frozen=True)
class BFFConfig:
    """Settings of the Bayesian Floor Field baseline (BFF's own defaults)."""

    cell_m: float = 1.0
    """Side of a square grid cell, metres (BFF's s20 prior is at 1 m per cell)."""
    num_directions: int = 8
    """Direction bins D; bin i is centred at i·2π/D counter-clockwise from +x, ±π/D."""
    alpha: float = 5.0
    """Dirichlet concentration of the prior: how many observations the prior is worth."""
    margin_m: float = 1.0
    """Margin added around the samples' bounding box when the grid is built from them, metres."""
    min_speed_mps: float = MOVING_MIN_SPEED_MPS
    """Only samples at least this fast are counted. The heading of a standing or shuffling
    person is tracking jitter, which would flatten the histograms towards uniform; the
    in-sample ceiling and the moving NLL use the same 0.3 m/s. 0 counts every sample, as BFF
    does on ATC (where nearly everyone walks)."""

    def __post_init__(self) -> None:
        check_number("bff.cell_m", self.cell_m, above=0.0)
        if not isinstance(self.num_directions, int) or isinstance(self.num_directions, bool):
            raise ConfigError(f"bff.num_directions={self.num_directions!r}: expected an integer")
        check_number("bff.num_directions", self.num_directions, at_least=2)
        check_number("bff.alpha", self.alpha, above=0.0)
        check_number("bff.margin_m", self.margin_m, at_least=0.0)
        check_number("bff.min_speed_mps", self.min_speed_mps, at_least=0.0)

    @property
    def bin_width_rad(self) -> float:
        """Width of one direction bin, 2π/D."""
        return 2.0 * math.pi / self.num_directions


@dataclass(frozen=True)
class FloorGrid:
    """A grid of square cells in the frame of the samples."""

    origin_xy: tuple[float, float]
    """Lower-left corner of cell (0, 0), metres."""
    cell_m: float
    """Side of a cell, metres."""
    shape: tuple[int, int]
    """(rows along y, columns along x)."""

    @classmethod
    def around(cls, xy: npt.ArrayLike, cell_m: float, margin_m: float) -> FloorGrid:
        """The grid covering positions ``(N, 2)`` plus ``margin_m``, snapped to ``cell_m``."""
        p = _positions(xy, "xy")
        if len(p) == 0 or not np.isfinite(p).all():
            raise ValueError("need at least one finite position to build a grid around")
        origin = np.floor((p.min(axis=0) - margin_m) / cell_m) * cell_m
        cols, rows = np.floor((p.max(axis=0) + margin_m - origin) / cell_m).astype(int) + 1
        return cls((float(origin[0]), float(origin[1])), float(cell_m), (int(rows), int(cols)))

    def cell_index(self, xy: npt.ArrayLike) -> np.ndarray:
        """``(M,)`` int: the row-major index ``row · cols + col`` of each position ``(M, 2)``'s
        cell, or −1 outside the grid (and for non-finite positions)."""
        p = _positions(xy, "xy")
        finite = np.isfinite(p).all(axis=1)
        q = np.where(finite[:, None], p, 0.0)
        col = np.floor((q[:, 0] - self.origin_xy[0]) / self.cell_m).astype(np.int64)
        row = np.floor((q[:, 1] - self.origin_xy[1]) / self.cell_m).astype(np.int64)
        rows, cols = self.shape
        inside = finite & (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        return np.where(inside, row * cols + col, -1)

    def centres(self) -> np.ndarray:
        """``(rows · cols, 2)`` cell centres, row-major (the order of :meth:`cell_index`)."""
        rows, cols = self.shape
        x = self.origin_xy[0] + (np.arange(cols) + 0.5) * self.cell_m
        y = self.origin_xy[1] + (np.arange(rows) + 0.5) * self.cell_m
        gx, gy = np.meshgrid(x, y)  # (rows, cols)
        return np.column_stack([gx.ravel(), gy.ravel()])


def direction_bin(heading_rad: npt.ArrayLike, num_directions: int = 8) -> np.ndarray:
    """``(...)`` int: the direction bin of each heading (rad, any range), bin i centred at
    i·2π/D; non-finite headings get bin 0 (callers mask them)."""
    a = np.asarray(heading_rad, dtype=float)
    a = np.where(np.isfinite(a), a, 0.0)
    width = 2.0 * math.pi / num_directions
    return np.asarray(np.floor(wrap_angle(a) / width + 0.5).astype(np.int64) % num_directions)


class BayesianFloorField:
    """BFF's per-cell direction distributions as a :class:`~egonemo.field.MoDField`.

    ``log_prob`` is the exact density of the histogram (speed prior × ``p_bin / (2π/D)``);
    ``query`` is its moment-matched mixture: one component per bin, weighted by the bin's
    probability, centred on the bin with the heading std of a uniform bin (width/√12) and the
    speed prior's mean and std, uncorrelated. Outside the grid both are the uniform prior.

    Args:
        grid: the cells.
        counts: (rows, cols, D) counted headings per cell and bin.
        prior: (rows, cols, D) non-negative prior per cell, each cell's sum > 0.
        speed_prior: the Gaussian over speed (BFF has no speed model).
        cfg: the settings (``alpha`` and ``num_directions`` are used here).
    """

    def __init__(
        self,
        grid: FloorGrid,
        counts: np.ndarray,
        prior: np.ndarray,
        speed_prior: SpeedFloor,
        cfg: BFFConfig,
    ) -> None:
        expected = (*grid.shape, cfg.num_directions)
        for name, value in (("counts", counts), ("prior", prior)):
            if np.shape(value) != expected:
                raise ValueError(
                    f"{name} has shape {np.shape(value)}; the grid of {grid.shape[0]} x "
                    f"{grid.shape[1]} cells with {cfg.num_directions} directions needs {expected}"
                )
        if not isinstance(speed_prior, SpeedFloor):
            raise TypeError(
                f"speed_prior must be an egonemo.yardsticks.SpeedFloor, got "
                f"{type(speed_prior).__name__} (fit one with SpeedFloor.fit(speed_mps))"
            )
        _check_prior(prior)
        self.grid = grid
        self.counts = np.asarray(counts, dtype=np.int64)
        """(rows, cols, D) counted headings per cell and bin."""
        self.prior = np.asarray(prior, dtype=float)
        """(rows, cols, D) the prior per cell."""
        self.speed_prior = speed_prior
        self.cfg = cfg
        scaled = cfg.alpha * self.prior + self.counts
        self.cell_posterior = scaled / scaled.sum(axis=-1, keepdims=True)
        """(rows, cols, D) the posterior mean p_i of every cell."""

    @classmethod
    def fit(
        cls,
        xy: npt.ArrayLike,
        speed_mps: npt.ArrayLike,
        heading_rad: npt.ArrayLike,
        speed_prior: SpeedFloor,
        cfg: BFFConfig | None = None,
        prior: Prior | None = None,
        *,
        grid: FloorGrid | None = None,
    ) -> BayesianFloorField:
        """The field of samples ``(N,)`` at positions ``xy (N, 2)``.

        Samples at least ``cfg.min_speed_mps`` fast are counted per cell and direction bin.
        The grid is ``FloorGrid.around(xy, cfg.cell_m, cfg.margin_m)`` unless ``grid`` is
        given (then samples outside it are not counted). ``prior``: uniform by default, an
        array ``(rows, cols, D)`` over the grid's cells, or a function of cell centres
        ``(M, 2)`` (row-major, :meth:`FloorGrid.centres`) returning ``(M, D)``.
        """
        cfg = BFFConfig() if cfg is None else cfg
        p = _positions(xy, "xy")
        s = np.asarray(speed_mps, dtype=float)
        a = np.asarray(heading_rad, dtype=float)
        if s.shape != (len(p),) or a.shape != (len(p),):
            raise ValueError(
                f"need xy (N, 2) and speed_mps, heading_rad (N,); got xy {p.shape}, "
                f"speed_mps {s.shape}, heading_rad {a.shape}"
            )
        for name, value in (("xy", p), ("speed_mps", s), ("heading_rad", a)):
            if not np.isfinite(value).all():
                raise ValueError(f"{name} has non-finite values; drop those samples first")
        if grid is None:
            if len(p) == 0:
                raise ValueError("no samples to build the grid around; pass grid= to fit none")
            grid = FloorGrid.around(p, cfg.cell_m, cfg.margin_m)
        elif not math.isclose(grid.cell_m, cfg.cell_m):
            raise ValueError(f"grid.cell_m={grid.cell_m} differs from cfg.cell_m={cfg.cell_m}")
        d = cfg.num_directions
        cell = grid.cell_index(p)
        keep = (cell >= 0) & (s >= cfg.min_speed_mps)
        flat = cell[keep] * d + direction_bin(a[keep], d)
        num_cells = grid.shape[0] * grid.shape[1]
        counts = np.bincount(flat, minlength=num_cells * d).reshape(*grid.shape, d)
        return cls(grid, counts, _prior_array(prior, grid, d), speed_prior, cfg)

    # ------------------------------------------------------------------ the MoDField

    def contains(self, xy: npt.ArrayLike) -> np.ndarray:
        """``(M,)`` bool: positions ``(M, 2)`` inside the grid (elsewhere: the uniform prior)."""
        return np.asarray(self.grid.cell_index(xy) >= 0)

    def posterior(self, xy: npt.ArrayLike) -> np.ndarray:
        """``(M, D)`` direction probabilities at positions ``(M, 2)``; uniform outside the grid."""
        d = self.cfg.num_directions
        cell = self.grid.cell_index(xy)
        out = np.full((len(cell), d), 1.0 / d)
        inside = cell >= 0
        out[inside] = self.cell_posterior.reshape(-1, d)[cell[inside]]
        return out

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        """``(M,)`` log density over (m/s, rad) of velocities at positions ``(M, 2)``.

        Exact: ``log N(speed; speed prior) + log(p_bin / (2π/D))`` (NaN for a non-finite
        heading). With ``heading_std_rad``: the :meth:`query` mixture's log density with every
        component's heading std set to it (the paper's fixed-angular-variance variant).
        """
        m = check_query_shapes(xy, speed, heading)
        if heading_std_rad is not None:
            if not (math.isfinite(heading_std_rad) and heading_std_rad > 0):
                raise ValueError(f"heading_std_rad must be finite and > 0, got {heading_std_rad}")
            return mixture_log_prob(self.query(xy), speed, heading, heading_std_rad)
        a = np.broadcast_to(np.asarray(heading, dtype=float), (m,))
        p_bin = self.posterior(xy)[np.arange(m), direction_bin(a, self.cfg.num_directions)]
        # The floor is log N(speed) − log 2π; adding log 2π leaves the speed density alone.
        log_speed = self.speed_prior.log_prob(xy, speed, heading) + math.log(2.0 * math.pi)
        with np.errstate(divide="ignore"):
            out = log_speed + np.log(p_bin) - math.log(self.cfg.bin_width_rad)
        return np.asarray(np.where(np.isfinite(a), out, np.nan))

    def query(self, xy: npt.ArrayLike) -> SWGMM:
        """The moment-matched mixtures at positions ``(M, 2)``: an SWGMM of batch ``(M,)`` with
        D components (weights p_i, heading means at the bin centres, heading std width/√12,
        the speed prior's mean and std, no correlation), float64."""
        d = self.cfg.num_directions
        with np.errstate(divide="ignore"):
            log_w = torch.as_tensor(np.log(self.posterior(xy)), dtype=torch.float64)
        width = self.cfg.bin_width_rad
        return SWGMM.from_parameters(
            log_w,
            torch.full_like(log_w, self.speed_prior.mean_speed_mps),
            (torch.arange(d, dtype=torch.float64) * width).expand_as(log_w),
            torch.full_like(log_w, self.speed_prior.std_speed_mps),
            torch.full_like(log_w, width / math.sqrt(12.0)),
            torch.zeros_like(log_w),
        )

    # ------------------------------------------------------------------ BFF's own metric

    def likelihood(self, xy: npt.ArrayLike, heading: npt.ArrayLike) -> float:
        """BFF's average likelihood: the mean over headings ``(M,)`` observed at positions
        ``(M, 2)`` of the probability of the observed heading's bin (not a log, not a density;
        uniform ``1/D`` outside the grid)."""
        p = _positions(xy, "xy")
        a = np.asarray(heading, dtype=float)
        if a.shape != (len(p),) or len(p) == 0:
            raise ValueError(
                f"likelihood needs xy (M, 2) and heading (M,) with M > 0; got xy {p.shape}, "
                f"heading {a.shape}"
            )
        if not np.isfinite(a).all():
            raise ValueError("heading has non-finite values; drop those samples first")
        bins = direction_bin(a, self.cfg.num_directions)
        return float(self.posterior(p)[np.arange(len(p)), bins].mean())


def _positions(xy: npt.ArrayLike, name: str) -> np.ndarray:
    p = np.asarray(xy, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name} must be positions (M, 2), got shape {p.shape}")
    return p


def _prior_array(prior: Prior | None, grid: FloorGrid, num_directions: int) -> np.ndarray:
    """The prior as ``(rows, cols, D)``, from None (uniform), an array or a function."""
    shape = (*grid.shape, num_directions)
    if prior is None:
        return np.full(shape, 1.0 / num_directions)
    if callable(prior):
        centres = grid.centres()
        values = np.asarray(prior(centres), dtype=float)
        if values.shape != (len(centres), num_directions):
            raise ValueError(
                f"the prior function returned shape {values.shape} for {len(centres)} cell "
                f"centres; expected ({len(centres)}, {num_directions})"
            )
        return values.reshape(shape)
    values = np.asarray(prior, dtype=float)
    if values.shape != shape:
        raise ValueError(
            f"prior has shape {values.shape}; the grid has {grid.shape[0]} x {grid.shape[1]} "
            f"cells (FloorGrid.around(xy, cfg.cell_m, cfg.margin_m), or pass grid=), so "
            f"expected {shape}"
        )
    return values


def _check_prior(prior: np.ndarray) -> None:
    values = np.asarray(prior, dtype=float)
    if not np.isfinite(values).all() or (values < 0).any():
        raise ValueError("the prior must be finite and non-negative")
    empty = values.sum(axis=-1) <= 0
    if empty.any():
        row, col = np.argwhere(empty)[0]
        raise ValueError(
            f"the prior sums to 0 in {int(empty.sum())} cell(s), e.g. row {row}, column {col}; "
            "every cell needs a positive total"
        )
