"""The paper's pictures, each a function drawing on a given matplotlib Axes.

- :func:`plot_motion_map`: velocity modes as arrows on a grid over the scan; opacity = mixture
  weight × the model's frequency score there (no arrow where the score is below
  :data:`MIN_FREQUENCY`: the model says nobody walks there), length = speed, hue = heading on
  the cyclic ``hsv`` colormap (right red, up light green, left cyan, down purple, as in the
  paper), with :func:`add_colour_wheel` as its legend. The arrows come from
  :func:`motion_map_arrows`, the scan's points from :func:`scan_points_to_draw`.
- :func:`plot_frequency_map`, :func:`plot_visibility`: BEV maps on the crop.
- :func:`plot_lidar_bev`: a scan from above, coloured by height from navy to yellow.
- :func:`plot_nll_map`: the per-cell mean NLL of test samples.
- :func:`plot_flow`: the observed (or simulated ground-truth) flow, per-cell mean velocity.
- :func:`plot_training_curves`: losses and the sanity NLL from a run's CSV logs.

Functions take results (fields, arrays, run folders) and an Axes and return the Axes; they
never create figures or save files, so callers compose them (the CLI and the demo report do).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
import torch
from matplotlib.axes import Axes
from matplotlib.colors import Colormap

from egonemo.data.grid import CROP_EXTENT
from egonemo.field import MoDField

if TYPE_CHECKING:
    from egonemo.evaluate import SplitScore

Extent = tuple[float, float, float, float]
"""``(x_min, x_max, y_min, y_max)`` in metres, base frame."""

CENTRAL_EXTENT: Extent = (-5.0, 5.0, -5.0, 5.0)
"""The paper's evaluation region."""

HEADING_CMAP = "hsv"
"""Cyclic colormap of headings: 0 red, π/2 light green, π cyan, 3π/2 purple."""

MIN_FREQUENCY = 0.05
"""Frequency score below which a motion map draws no arrow. The mixture head answers at every
position, walls and furniture included; where the frequency head scores the position below
this (behind walls, in space no one walks in) that answer is no prediction, and the map is
left empty there instead of drawing it faintly."""

MAX_SCAN_POINTS = 20_000
"""Most scan points a motion map draws under its arrows (a random subset of those in the height
band: a scan has ~10⁵, and the walls read as well from a fifth of them)."""

SCAN_BAND_ABOVE_FLOOR_M = (0.3, 2.0)
"""Heights above the scan's floor whose points a motion map draws: walls, furniture and people,
not the floor (whose returns would grey out the walkable space) or the ceiling. The same band
as the occupancy input's (:func:`egonemo.model.occupancy.occupancy_image`)."""


def heading_colours(
    heading_rad: npt.ArrayLike, alpha: npt.ArrayLike | None = None, cmap: str = HEADING_CMAP
) -> np.ndarray:
    """RGBA ``(N, 4)`` of headings on the cyclic colormap, with optional opacities ``(N,)``."""
    h = np.mod(np.asarray(heading_rad, dtype=float), 2 * math.pi) / (2 * math.pi)
    colours = np.asarray(plt.get_cmap(cmap)(h), dtype=float).reshape(-1, 4)
    if alpha is not None:
        colours[:, 3] = np.clip(np.asarray(alpha, dtype=float).reshape(-1), 0.0, 1.0)
    return colours


def grid_centres(extent: Extent, cell_m: float) -> np.ndarray:
    """``(M, 2)`` centres of ``cell_m`` cells tiling ``extent``, row by row."""
    x0, x1, y0, y1 = extent
    xs = np.arange(x0 + cell_m / 2, x1, cell_m)
    ys = np.arange(y0 + cell_m / 2, y1, cell_m)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def mode_arrows(
    field: MoDField, extent: Extent, cell_m: float = 0.5, min_weight: float = 0.05
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions ``(A, 2)``, speeds, headings and weights ``(A,)`` of the modes to draw.

    One arrow per component heavier than ``min_weight`` at each cell centre where the field
    has support.
    """
    centres = grid_centres(extent, cell_m)
    centres = centres[np.asarray(field.contains(centres), dtype=bool)]
    if len(centres) == 0:
        empty = np.zeros(0)
        return np.zeros((0, 2)), empty, empty, empty
    with torch.inference_mode():
        arr = field.query(centres).to_numpy()
    keep = arr.weights > min_weight  # (M, K)
    cell = np.broadcast_to(np.arange(len(centres))[:, None], keep.shape)[keep]
    return centres[cell], arr.mean_speed_mps[keep], arr.mean_heading_rad[keep], arr.weights[keep]


def _arrows(
    ax: Axes,
    xy: np.ndarray,
    speed: np.ndarray,
    heading: np.ndarray,
    alpha: np.ndarray,
    scale_m_per_mps: float,
    width: float,
) -> None:
    length = scale_m_per_mps * np.maximum(speed, 0.0)
    ax.quiver(
        xy[:, 0],
        xy[:, 1],
        length * np.cos(heading),
        length * np.sin(heading),
        color=heading_colours(heading, alpha),
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=width,
        pivot="tail",
        zorder=3,
    )


def _frame(ax: Axes, extent: Extent, title: str | None) -> Axes:
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    return ax


class MapArrows(NamedTuple):
    """The arrows of a motion map, one per drawn mode: positions ``(A, 2)`` in metres, mean
    speeds (m/s), mean headings (rad), mixture weights and opacities, each ``(A,)``."""

    xy: np.ndarray
    speed_mps: np.ndarray
    heading_rad: np.ndarray
    weight: np.ndarray
    alpha: np.ndarray


def grid_values_at(
    grid: npt.ArrayLike, xy: npt.ArrayLike, extent: Extent = CROP_EXTENT
) -> np.ndarray:
    """``(M,)`` values of a ``(H, W)`` map over ``extent`` (indexed ``[iy, ix]``, as
    :mod:`egonemo.data.grid`) in the cells holding positions ``(M, 2)``; 0 outside the map."""
    image = np.asarray(grid, dtype=float)
    h, w = image.shape
    x0, x1, y0, y1 = extent
    pos = np.asarray(xy, dtype=float).reshape(-1, 2)
    ix = np.floor((pos[:, 0] - x0) / (x1 - x0) * w).astype(np.int64)
    iy = np.floor((pos[:, 1] - y0) / (y1 - y0) * h).astype(np.int64)
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    values = np.zeros(len(pos))
    values[inside] = image[iy[inside], ix[inside]]
    return values


def motion_map_arrows(
    field: MoDField,
    extent: Extent,
    cell_m: float = 0.5,
    min_weight: float = 0.05,
    frequency: npt.ArrayLike | None = None,
    visible: npt.ArrayLike | None = None,
    min_frequency: float = MIN_FREQUENCY,
) -> MapArrows:
    """The arrows of :func:`plot_motion_map`: the modes of :func:`mode_arrows`, with opacity
    = weight × the frequency score of the arrow's cell relative to the map's highest.

    ``frequency``: the ``(100, 100)`` score map in [0, 1] over the crop (``field.frequency_map()``);
    cells scoring below ``min_frequency`` get no arrow, and the busiest cell's arrows have their
    weight as opacity (scores are relative to a scan's busiest cells, and rarely reach 1, so
    the raw score would fade every arrow of a quiet scan). ``visible``: the scan's ``(100, 100)``
    visibility mask, for a model without a frequency head; unseen cells get no arrow. Without
    either, opacity = weight.
    """
    xy, speed, heading, weight = mode_arrows(field, extent, cell_m, min_weight)
    score = np.ones(len(xy))
    keep = np.ones(len(xy), dtype=bool)
    if frequency is not None:
        raw = grid_values_at(frequency, xy)
        keep &= raw >= min_frequency
        top = max(float(np.max(frequency)), min_frequency)
        score = np.minimum(raw / top, 1.0)
    if visible is not None:
        keep &= grid_values_at(np.asarray(visible, dtype=float), xy) > 0.5
    alpha = weight * score
    return MapArrows(xy[keep], speed[keep], heading[keep], weight[keep], alpha[keep])


def draw_mode_arrows(
    ax: Axes,
    field: MoDField,
    extent: Extent,
    cell_m: float = 0.5,
    min_weight: float = 0.05,
    scale_m_per_mps: float = 0.6,
    frequency: npt.ArrayLike | None = None,
    visible: npt.ArrayLike | None = None,
    min_frequency: float = MIN_FREQUENCY,
) -> None:
    """The arrows of :func:`plot_motion_map` alone (no axes set-up), e.g. under trajectories;
    ``frequency``, ``visible`` and ``min_frequency`` as :func:`motion_map_arrows`."""
    arrows = motion_map_arrows(field, extent, cell_m, min_weight, frequency, visible, min_frequency)
    _arrows(
        ax, arrows.xy, arrows.speed_mps, arrows.heading_rad, arrows.alpha, scale_m_per_mps,
        width=0.004,
    )  # fmt: skip


def scan_points_to_draw(
    points: npt.ArrayLike,
    extent: Extent = CROP_EXTENT,
    max_points: int = MAX_SCAN_POINTS,
    band_above_floor_m: tuple[float, float] | None = SCAN_BAND_ABOVE_FLOOR_M,
    seed: int = 0,
) -> np.ndarray:
    """``(P, 2)`` positions of the scan's points ``(N, 3+)`` to draw from above: those inside
    ``extent`` and, unless ``band_above_floor_m`` is None, at those heights above the scan's
    floor (:func:`~egonemo.model.occupancy.estimate_floor_z`); at most ``max_points`` of them,
    a random subset drawn with ``seed``, in the scan's order."""
    from egonemo.model.occupancy import estimate_floor_z

    p = np.asarray(points, dtype=float)
    p = p[np.isfinite(p[:, :3]).all(axis=1)]
    x0, x1, y0, y1 = extent
    p = p[(p[:, 0] >= x0) & (p[:, 0] < x1) & (p[:, 1] >= y0) & (p[:, 1] < y1)]
    if band_above_floor_m is not None and len(p):
        height = p[:, 2] - float(estimate_floor_z(torch.from_numpy(p[:, :3])))
        p = p[(height >= band_above_floor_m[0]) & (height < band_above_floor_m[1])]
    if len(p) > max_points:
        chosen = np.random.default_rng(seed).choice(len(p), size=max_points, replace=False)
        p = p[np.sort(chosen)]
    return np.asarray(p[:, :2])


def plot_motion_map(
    ax: Axes,
    field: MoDField,
    extent: Extent = CROP_EXTENT,
    cell_m: float = 0.5,
    min_weight: float = 0.05,
    scale_m_per_mps: float = 0.6,
    title: str | None = "motion map",
    *,
    frequency: npt.ArrayLike | None = None,
    visible: npt.ArrayLike | None = None,
    points: npt.ArrayLike | None = None,
    min_frequency: float = MIN_FREQUENCY,
    max_points: int = MAX_SCAN_POINTS,
    caption: bool = True,
) -> Axes:
    """Velocity modes of ``field`` as arrows on a ``cell_m`` grid over ``extent``, over the scan.

    ``frequency`` (the model's ``(100, 100)`` score map over the crop) or, for a model without
    a frequency head, ``visible`` (the scan's visibility mask) say where the map knows people
    walk: :func:`motion_map_arrows`. ``points``: the scan ``(N, 3+)``, drawn in grey under the
    arrows (:func:`scan_points_to_draw`, at most ``max_points``). A caption under the x label
    says what the opacity and the grey points mean (``caption=False``: none, for a figure of
    many panels that explains them once).
    """
    parts: list[str] = []
    if points is not None:
        xy = scan_points_to_draw(points, extent, max_points)
        ax.scatter(
            xy[:, 0], xy[:, 1], s=0.3, c="0.55", linewidths=0, zorder=1, rasterized=True,
            label="scan",
        )  # fmt: skip
    draw_mode_arrows(
        ax, field, extent, cell_m, min_weight, scale_m_per_mps, frequency, visible, min_frequency
    )
    ax.plot(0.0, 0.0, marker="^", color="k", ms=8, zorder=4)  # the sensor
    if frequency is not None:
        top = float(np.max(frequency))
        parts.append(
            f"opacity = mode weight × frequency score / its highest ({top:.2f}); no arrow "
            f"below a score of {min_frequency:g}"
        )
    else:
        parts.append("opacity = mode weight")
    if visible is not None:
        parts.append("no arrow where the scan saw nothing")
    if points is not None:
        lo, hi = SCAN_BAND_ABOVE_FLOOR_M
        parts.append(f"grey: scan points {lo:g}–{hi:g} m above the floor")
    _frame(ax, extent, title)
    if not caption:
        return ax
    # Under the x label, wherever the layout puts it (a caption line of the figure).
    ax.annotate(
        "; ".join(parts), xy=(0.5, 0.0), xycoords=ax.xaxis.label, xytext=(0.0, -3.0),
        textcoords="offset points", ha="center", va="top", fontsize=7, color="0.25",
    )  # fmt: skip
    return ax


def add_colour_wheel(
    ax: Axes,
    bounds: tuple[float, float, float, float] = (0.78, 0.78, 0.2, 0.2),
    cmap: str = HEADING_CMAP,
) -> Axes:
    """A heading colour wheel inset into ``ax`` (``bounds`` in axes fractions); returns it."""
    wheel = ax.inset_axes(bounds, projection="polar")
    theta = np.linspace(0.0, 2 * math.pi, 181)
    radius = np.array([0.55, 1.0])
    t, _ = np.meshgrid(theta, radius)
    wheel.pcolormesh(
        theta, radius, t[:-1, :-1], cmap=cmap, vmin=0.0, vmax=2 * math.pi, shading="flat"
    )
    wheel.set_yticks([])
    wheel.set_xticks(np.radians([0, 90, 180, 270]))
    wheel.set_xticklabels(["0°", "90°", "180°", "270°"], fontsize=6)
    wheel.tick_params(pad=-2)
    wheel.set_facecolor((1, 1, 1, 0))
    return wheel


def _bev_image(
    ax: Axes,
    image: np.ndarray,
    cmap: str | Colormap,
    vmin: float,
    vmax: float,
    extent: Extent,
    title: str | None,
    colorbar_label: str | None,
) -> Axes:
    im = ax.imshow(
        np.asarray(image, dtype=float),
        origin="lower",
        extent=extent,
        cmap=cmap,
        vmin=vmin,
        vmax=vmax,
        interpolation="nearest",
    )
    if colorbar_label is not None:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=colorbar_label)
    return _frame(ax, extent, title)


def plot_frequency_map(
    ax: Axes,
    frequency: npt.ArrayLike,
    extent: Extent = CROP_EXTENT,
    title: str | None = "frequency",
) -> Axes:
    """A ``(H, W)`` frequency score map in [0, 1], indexed ``[iy, ix]`` over the crop."""
    return _bev_image(ax, np.asarray(frequency), "magma", 0.0, 1.0, extent, title, "score")


def plot_visibility(
    ax: Axes, visible: npt.ArrayLike, extent: Extent = CROP_EXTENT, title: str | None = "visibility"
) -> Axes:
    """A ``(H, W)`` visibility mask (white: seen, black: beyond the farthest return)."""
    return _bev_image(ax, np.asarray(visible, dtype=float), "gray", 0.0, 1.0, extent, title, None)


def plot_lidar_bev(
    ax: Axes,
    points: npt.ArrayLike,
    extent: Extent = CROP_EXTENT,
    z_range_m: tuple[float, float] | None = None,
    point_size: float = 0.4,
    title: str | None = "LiDAR (bird's-eye view)",
) -> Axes:
    """A scan ``(N, 3+)`` from above, coloured by height from navy (low) to yellow (high)."""
    p = np.asarray(points, dtype=float)
    x0, x1, y0, y1 = extent
    inside = (p[:, 0] >= x0) & (p[:, 0] < x1) & (p[:, 1] >= y0) & (p[:, 1] < y1)
    p = p[inside]
    lo, hi = (
        z_range_m
        if z_range_m is not None
        else (
            (float(np.percentile(p[:, 2], 1)), float(np.percentile(p[:, 2], 99)))
            if len(p)
            else (0.0, 1.0)
        )
    )
    order = np.argsort(p[:, 2])  # high points on top
    sc = ax.scatter(
        p[order, 0], p[order, 1], c=p[order, 2], s=point_size, cmap="cividis", vmin=lo, vmax=hi,
        linewidths=0, rasterized=True,
    )  # fmt: skip
    ax.figure.colorbar(sc, ax=ax, fraction=0.046, pad=0.04, label="z [m]")
    ax.set_facecolor("black")
    return _frame(ax, extent, title)


def cell_means(
    xy: npt.ArrayLike, values: npt.ArrayLike, extent: Extent, cell_m: float
) -> np.ndarray:
    """``(H, W)`` mean of ``values (N,)`` at ``xy (N, 2)`` per cell of ``extent`` (NaN: empty)."""
    pos = np.asarray(xy, dtype=float)
    cell, ok, (h, w) = _cells(pos, extent, cell_m)
    counts = np.bincount(cell, minlength=w * h)
    sums = np.bincount(cell, weights=np.asarray(values, dtype=float)[ok], minlength=w * h)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / counts, np.nan).reshape(h, w)


def plot_nll_map(
    ax: Axes,
    xy: npt.ArrayLike,
    nll: npt.ArrayLike,
    extent: Extent = CENTRAL_EXTENT,
    cell_m: float = 0.5,
    vmax: float | None = None,
    title: str | None = "NLL per cell",
) -> Axes:
    """Per-cell mean NLL of test samples (the cells the paper's score averages)."""
    image = cell_means(xy, nll, extent, cell_m)
    finite = image[np.isfinite(image)]
    top = vmax if vmax is not None else (float(np.percentile(finite, 95)) if len(finite) else 1.0)
    low = float(finite.min()) if len(finite) else 0.0
    return _bev_image(ax, image, "viridis", min(low, top - 1e-6), top, extent, title, "NLL [nats]")


def plot_flow(
    ax: Axes,
    xy: npt.ArrayLike,
    speed_mps: npt.ArrayLike,
    heading_rad: npt.ArrayLike,
    extent: Extent = CROP_EXTENT,
    cell_m: float = 1.0,
    scale_m_per_mps: float = 0.6,
    title: str | None = "observed flow",
) -> Axes:
    """Per-cell mean velocity of motion samples as arrows (opacity grows with the count)."""
    pos = np.asarray(xy, dtype=float)
    speed = np.asarray(speed_mps, dtype=float)
    heading = np.asarray(heading_rad, dtype=float)
    vx = cell_means(pos, speed * np.cos(heading), extent, cell_m)
    vy = cell_means(pos, speed * np.sin(heading), extent, cell_m)
    iy, ix = np.nonzero(np.isfinite(vx))
    x0, _, y0, _ = extent
    centres = np.stack([x0 + (ix + 0.5) * cell_m, y0 + (iy + 0.5) * cell_m], axis=-1)
    u, v = vx[iy, ix], vy[iy, ix]
    n = _cell_counts(pos, extent, cell_m)[iy, ix]
    alpha = 0.3 + 0.7 * np.log1p(n) / np.log1p(max(int(n.max(initial=1)), 1))
    _arrows(ax, centres, np.hypot(u, v), np.arctan2(v, u), alpha, scale_m_per_mps, width=0.005)
    return _frame(ax, extent, title)


def _cells(
    xy: np.ndarray, extent: Extent, cell_m: float
) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """Flat cell index of each position inside ``extent``, the inside mask, and (H, W)."""
    x0, x1, y0, y1 = extent
    w, h = round((x1 - x0) / cell_m), round((y1 - y0) / cell_m)
    ix = np.floor((xy[:, 0] - x0) / cell_m).astype(int)
    iy = np.floor((xy[:, 1] - y0) / cell_m).astype(int)
    ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    return iy[ok] * w + ix[ok], ok, (h, w)


def _cell_counts(xy: np.ndarray, extent: Extent, cell_m: float) -> np.ndarray:
    cell, _, (h, w) = _cells(xy, extent, cell_m)
    return np.bincount(cell, minlength=w * h).reshape(h, w)


def read_metrics(run_dir: str | Path) -> list[dict[str, str]]:
    """Rows of every ``logs/csv/version_*/metrics.csv`` of a run, in order of version."""
    files = sorted(
        Path(run_dir).glob("logs/csv/version_*/metrics.csv"),
        key=lambda p: int(p.parent.name.removeprefix("version_")),
    )
    rows: list[dict[str, str]] = []
    for f in files:
        with f.open() as handle:
            rows += list(csv.DictReader(handle))
    return rows


def plot_training_curves(
    ax: Axes, run_dirs: dict[str, str | Path], title: str | None = "training"
) -> Axes:
    """Training loss per step (thin) and sanity NLL per epoch (markers) of named runs."""
    for i, (name, run_dir) in enumerate(run_dirs.items()):
        colour = f"C{i}"
        rows = read_metrics(run_dir)
        train = [(float(r["step"]), float(r["train/loss"])) for r in rows if r.get("train/loss")]
        val = [(float(r["step"]), float(r["val/nll"])) for r in rows if r.get("val/nll")]
        if train:
            ax.plot(
                *zip(*train, strict=True),
                color=colour,
                lw=0.8,
                alpha=0.6,
                label=f"{name} train loss",
            )
        if val:
            ax.plot(
                *zip(*val, strict=True),
                "o-",
                color=colour,
                lw=1.5,
                ms=4,
                label=f"{name} sanity NLL",
            )
    ax.set_xlabel("step")
    ax.set_ylabel("nats")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    if title:
        ax.set_title(title)
    return ax


def reliability_curves(
    rows: list[SplitScore], split: str | None = None
) -> list[tuple[str, tuple[int, ...]]]:
    """``(label, counts)`` of every row with heading masses (on ``split`` if given), for
    :func:`plot_reliability`; the floor has none."""
    return [
        (f"{r.method} ({r.split})", r.heading_mass_counts)
        for r in rows
        if r.heading_mass_counts and (split is None or r.split == split)
    ]


def plot_reliability(ax: Axes, rows: list[tuple[str, tuple[int, ...]]]) -> Axes:
    """Heading calibration: for each ``(label, counts)`` of heading masses
    (:func:`egonemo.yardsticks.reliability`), the share of moving samples inside the predicted
    central α region against α. On the diagonal: calibrated; below it: overconfident (the
    regions are too narrow or point the wrong way); above: underconfident."""
    from egonemo.yardsticks import reliability

    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for label, counts in rows:
        levels, shares = reliability(counts)
        ax.plot(
            np.concatenate([[0.0], levels]),
            np.concatenate([[0.0], shares]),
            marker=".",
            label=label,
        )
    for level in (0.5, 0.9):
        ax.axvline(level, color="0.85", lw=0.8, zorder=0)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("nominal mass of the central heading region α")
    ax.set_ylabel("share of moving samples inside it")
    ax.legend(fontsize=8, loc="upper left")
    return ax
