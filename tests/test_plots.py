"""Figures render off-screen, are not blank, and draw what they promise."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

from egonemo import plots
from egonemo.mixture import SWGMM


class SplitField:
    """Heading 0 (east) for x < 0 and π (west) for x ≥ 0; a 0.3-weight mode north everywhere."""

    def query(self, xy: np.ndarray) -> SWGMM:
        xy = np.asarray(xy, dtype=float)
        m = len(xy)
        east_west = np.where(xy[:, 0] < 0, 0.0, math.pi)
        heading = np.stack([east_west, np.full(m, math.pi / 2)], axis=-1)
        weights = np.tile([0.7, 0.3], (m, 1))
        speed = np.tile([1.2, 0.6], (m, 1))
        cov = np.tile(np.diag([0.05, 0.1]), (m, 2, 1, 1))
        return SWGMM(weights, speed, heading, cov)

    def log_prob(self, xy, speed, heading, heading_std_rad=None):  # type: ignore[no-untyped-def]
        return self.query(xy).log_prob(speed, heading, heading_std_rad).numpy()

    def contains(self, xy: np.ndarray) -> np.ndarray:
        return np.abs(np.asarray(xy)[:, 1]) < 4.0  # a band: nothing drawn outside it


def pixels(fig: Figure) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float)


def assert_not_blank(fig: Figure, min_std: float = 10.0) -> None:
    assert pixels(fig).std() > min_std


def test_heading_colours_follow_the_paper() -> None:
    c = plots.heading_colours([0.0, math.pi / 2, math.pi, 3 * math.pi / 2], alpha=[1, 0.5, 1, 1])
    assert c[0, 0] > 0.9 and c[0, 1] < 0.1 and c[0, 2] < 0.1  # right: red
    assert c[1, 1] > 0.9 and c[1, 2] < 0.1 and c[1, 3] == 0.5  # up: light green
    assert c[2, 0] < 0.1 and c[2, 1] > 0.9 and c[2, 2] > 0.9  # left: cyan
    assert c[3, 2] > 0.9 and c[3, 1] < 0.1  # down: purple/violet


def test_motion_map_arrows_follow_heading_weight_and_support() -> None:
    fig, ax = plt.subplots()
    plots.plot_motion_map(ax, SplitField(), extent=(-5, 5, -5, 5), cell_m=1.0)
    plots.add_colour_wheel(ax)
    quiver = next(c for c in ax.collections if isinstance(c, matplotlib.quiver.Quiver))
    xy, u, v = quiver.get_offsets(), np.asarray(quiver.U), np.asarray(quiver.V)
    colours = quiver.get_facecolors()
    assert len(xy) == 10 * 8 * 2  # 10 columns x 8 rows inside the band x 2 modes
    assert np.all(np.abs(xy[:, 1]) < 4)
    main = np.abs(v) < 1e-9  # the east/west modes
    west = main & (xy[:, 0] > 0)
    east = main & (xy[:, 0] < 0)
    assert np.all(u[east] > 0) and np.all(u[west] < 0)
    np.testing.assert_allclose(np.abs(u[main]), 0.6 * 1.2)  # length = scale x speed
    assert np.all(colours[east, 0] > 0.9) and np.all(colours[west, 2] > 0.9)  # red / cyan
    np.testing.assert_allclose(colours[main, 3], 0.7)  # opacity = weight
    np.testing.assert_allclose(colours[~main, 3], 0.3)
    assert_not_blank(fig)
    plt.close(fig)


def test_maps_and_scan_render() -> None:
    rng = np.random.default_rng(0)
    fig, axes = plt.subplots(1, 4, figsize=(12, 3))
    freq = np.zeros((100, 100))
    freq[40:60, :] = 1.0
    plots.plot_frequency_map(axes[0], freq)
    vis = np.zeros((100, 100), bool)
    vis[20:80, 20:80] = True
    plots.plot_visibility(axes[1], vis)
    pts = np.column_stack([rng.uniform(-10, 10, (3000, 2)), rng.uniform(-0.7, 2.0, 3000)])
    plots.plot_lidar_bev(axes[2], pts)
    xy = rng.uniform(-5, 5, (400, 2))
    plots.plot_nll_map(axes[3], xy, xy[:, 0] + 3.0)
    img = np.ma.filled(axes[3].images[0].get_array(), np.nan)
    # One finite cell per occupied 0.5 m cell, holding the mean of x + 3 of its samples.
    occupied = np.unique(np.floor((xy + 5) / 0.5).astype(int), axis=0)
    assert np.isfinite(img).sum() == len(occupied)
    col = occupied[0, 0]
    assert 3.0 - 5 + 0.5 * col <= img[occupied[0, 1], col] < 3.0 - 5 + 0.5 * (col + 1)
    assert_not_blank(fig)
    plt.close(fig)


def test_cell_means_by_hand() -> None:
    means = plots.cell_means(
        [[0.1, 0.1], [0.4, 0.2], [1.5, 0.5], [9, 9]], [1.0, 3.0, 5.0, 7.0], (0, 2, 0, 1), 1.0
    )
    np.testing.assert_array_equal(means, [[2.0, 5.0]])


def test_flow_arrows_average_velocities() -> None:
    fig, ax = plt.subplots()
    xy = np.array([[0.2, 0.2], [0.8, 0.6], [3.5, 3.5]])
    plots.plot_flow(
        ax,
        xy,
        [1.0, 1.0, 2.0],
        [0.0, math.pi / 2, math.pi],
        extent=(0, 4, 0, 4),
        cell_m=1.0,
        scale_m_per_mps=1.0,
    )
    quiver = ax.collections[0]
    np.testing.assert_allclose(quiver.get_offsets(), [[0.5, 0.5], [3.5, 3.5]])
    np.testing.assert_allclose(quiver.U, [0.5, -2.0], atol=1e-12)
    np.testing.assert_allclose(quiver.V, [0.5, 0.0], atol=1e-12)
    plt.close(fig)


def test_training_curves_from_csv_logs(tmp_path: Path) -> None:
    for version, rows in ((0, "0,2.0,\n1,1.5,\n1,,1.7\n"), (1, "2,1.2,\n2,,1.4\n")):
        d = tmp_path / "logs" / "csv" / f"version_{version}"
        d.mkdir(parents=True)
        (d / "metrics.csv").write_text("step,train/loss,val/nll\n" + rows)
    assert len(plots.read_metrics(tmp_path)) == 5
    fig, ax = plt.subplots()
    plots.plot_training_curves(ax, {"ours": tmp_path})
    lines = ax.get_lines()
    np.testing.assert_allclose(lines[0].get_ydata(), [2.0, 1.5, 1.2])
    np.testing.assert_allclose(lines[1].get_ydata(), [1.7, 1.4])
    assert_not_blank(fig, min_std=5.0)
    plt.close(fig)


def test_lidar_bev_colours_by_height() -> None:
    fig, ax = plt.subplots()
    pts = np.array([[1.0, 1.0, -0.7], [2.0, 2.0, 1.5]])
    plots.plot_lidar_bev(ax, pts, z_range_m=(-0.7, 1.5))
    fig.canvas.draw()
    colours = ax.collections[0].get_facecolors()
    assert colours[0, 2] > colours[0, 0]  # low: navy (blue over red)
    assert colours[1, 0] > 0.8 and colours[1, 1] > 0.8 and colours[1, 2] < 0.5  # high: yellow
    plt.close(fig)


@pytest.mark.parametrize("fn", [plots.plot_frequency_map, plots.plot_visibility])
def test_bev_maps_are_aligned_with_the_crop(fn) -> None:  # type: ignore[no-untyped-def]
    fig, ax = plt.subplots()
    fn(ax, np.ones((100, 100)))
    assert ax.images[0].get_extent() == [-10.0, 10.0, -10.0, 10.0]
    plt.close(fig)
