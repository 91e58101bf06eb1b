"""Figures render off-screen, are not blank, and draw what they promise."""

from __future__ import annotations

import math
import stat
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.quiver import Quiver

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


def _quiver(ax: Axes) -> Quiver:
    return next(c for c in ax.collections if isinstance(c, Quiver))


def _split_frequency() -> np.ndarray:
    """A (100, 100) score map over the crop: 0.5 for x < 0, 0.8 for x >= 0, 0 for y >= 2."""
    freq = np.zeros((100, 100))
    freq[:, :50] = 0.5  # ix < 50: x < 0
    freq[:, 50:] = 0.8
    freq[60:, :] = 0.0  # iy >= 60: y >= 2
    return freq


def test_motion_map_opacity_is_weight_times_relative_frequency() -> None:
    fig, ax = plt.subplots()
    plots.plot_motion_map(
        ax, SplitField(), extent=(-5, 5, -5, 5), cell_m=1.0, frequency=_split_frequency()
    )
    quiver = _quiver(ax)
    xy, v, alpha = quiver.get_offsets(), np.asarray(quiver.V), quiver.get_facecolors()[:, 3]
    # Rows y = -3.5 … 1.5 of the band |y| < 4 (y = 2.5, 3.5 score 0): 10 x 6 cells x 2 modes.
    assert len(xy) == 10 * 6 * 2
    assert np.all(xy[:, 1] < 2.0)
    main = np.abs(v) < 1e-9  # the 0.7-weight east/west modes; the others are the 0.3 north
    left = xy[:, 0] < 0
    # Scores relative to the map's highest, 0.8: the busiest cells show their weights.
    np.testing.assert_allclose(alpha[main & left], 0.7 * 0.5 / 0.8)
    np.testing.assert_allclose(alpha[main & ~left], 0.7)
    np.testing.assert_allclose(alpha[~main & left], 0.3 * 0.5 / 0.8)
    np.testing.assert_allclose(alpha[~main & ~left], 0.3)
    caption = " ".join(t.get_text() for t in ax.texts)
    assert "opacity = mode weight × frequency score / its highest (0.80)" in caption
    plt.close(fig)


@pytest.mark.parametrize(
    ("score", "drawn"),
    [(plots.MIN_FREQUENCY, True), (0.99 * plots.MIN_FREQUENCY, False), (0.0, False)],
    ids=["at-threshold", "just-below", "zero"],
)
def test_no_arrow_where_frequency_is_below_the_threshold(score: float, drawn: bool) -> None:
    freq = np.ones((100, 100))
    freq[:, 50:] = score  # x >= 0
    arrows = plots.motion_map_arrows(SplitField(), (-5, 5, -5, 5), 1.0, frequency=freq)
    assert np.all(arrows.xy[:, 0] < 0) != drawn
    assert len(arrows.xy) == (10 if drawn else 5) * 8 * 2
    np.testing.assert_allclose(
        arrows.alpha, arrows.weight * np.where(arrows.xy[:, 0] < 0, 1, score)
    )


def test_without_a_frequency_head_unseen_cells_stay_empty() -> None:
    visible = np.zeros((100, 100), dtype=bool)
    visible[:, :50] = True  # the scan saw x < 0 only
    fig, ax = plt.subplots()
    plots.plot_motion_map(ax, SplitField(), extent=(-5, 5, -5, 5), cell_m=1.0, visible=visible)
    quiver = _quiver(ax)
    assert len(quiver.get_offsets()) == 5 * 8 * 2 and np.all(quiver.get_offsets()[:, 0] < 0)
    np.testing.assert_allclose(sorted(set(quiver.get_facecolors()[:, 3])), [0.3, 0.7])
    assert "no arrow where the scan saw nothing" in " ".join(t.get_text() for t in ax.texts)
    plt.close(fig)


def test_grid_values_at_reads_the_cell_of_each_position() -> None:
    grid = np.arange(100 * 100, dtype=float).reshape(100, 100)  # value = 100 iy + ix
    xy = [[-9.95, -9.95], [0.0, 0.0], [0.19, -0.01], [9.99, 9.99], [10.0, 0.0], [-10.01, 0.0]]
    np.testing.assert_array_equal(
        plots.grid_values_at(grid, xy), [0, 50 * 100 + 50, 49 * 100 + 50, 9999, 0, 0]
    )


def _corridor_scan(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A floor at z = -0.7 (4000 points) and two walls y = ±2 at z in [0, 1] (3000 points)."""
    floor = np.column_stack([rng.uniform(-9, 9, (4000, 2)), np.full(4000, -0.7)])
    x = rng.uniform(-9, 9, 3000)
    walls = np.column_stack([x, np.where(rng.random(3000) < 0.5, -2.0, 2.0), rng.random(3000)])
    return floor, walls


def test_motion_map_draws_the_walls_of_the_scan_under_the_arrows() -> None:
    rng = np.random.default_rng(0)
    floor, walls = _corridor_scan(rng)
    beyond = np.array([[15.0, 0.0, 0.5]])  # outside the crop
    points = np.concatenate([floor, walls, beyond])[rng.permutation(7001)]
    fig, ax = plt.subplots()
    plots.plot_motion_map(ax, SplitField(), points=points, max_points=1000)
    scan = next(c for c in ax.collections if isinstance(c, PathCollection))
    drawn = scan.get_offsets()
    assert len(drawn) == 1000  # subsampled from the 3000 wall points
    assert len(np.unique(drawn, axis=0)) == 1000
    np.testing.assert_array_equal(np.abs(drawn[:, 1]), 2.0)  # walls only: no floor, no beyond
    assert {tuple(p) for p in drawn} <= {tuple(p) for p in walls[:, :2]}
    assert scan.get_zorder() < _quiver(ax).get_zorder()
    assert "grey: scan points" in " ".join(t.get_text() for t in ax.texts)
    plt.close(fig)


def test_scan_points_to_draw_keep_the_band_above_the_floor() -> None:
    floor = np.column_stack([np.linspace(-5, 5, 50), np.zeros(50), np.full(50, -0.7)])
    others = np.array([[1.0, 1.0, -0.5], [2.0, 2.0, 0.5], [3.0, 3.0, 1.29], [4.0, 4.0, 1.5]])
    drawn = plots.scan_points_to_draw(np.concatenate([floor, others]))
    # floor -0.7: heights 0.2 (no), 1.2 (yes), 1.99 (yes), 2.2 (no)
    np.testing.assert_array_equal(drawn, [[2.0, 2.0], [3.0, 3.0]])
    assert len(plots.scan_points_to_draw(np.concatenate([floor, others]), max_points=1)) == 1
    assert len(plots.scan_points_to_draw(floor, band_above_floor_m=None)) == 50


def test_plot_config_defaults_are_the_plots_constants() -> None:
    from egonemo.commands.plot import PlotConfig

    assert PlotConfig().min_frequency == plots.MIN_FREQUENCY
    assert PlotConfig().max_scan_points == plots.MAX_SCAN_POINTS


# --- egonemo plot on the command line ---------------------------------------------------------


def save_tiny_checkpoint(path: Path, preset_name: str = "motion-gs-freq-pni") -> Path:
    """A tiny untrained EgoNeMo of a preset (tests/model/conftest's) saved as a checkpoint."""
    import torch

    from egonemo.model.estimator import save_checkpoint
    from egonemo.model.network import EgoNeMo
    from tests.model.conftest import tiny_config

    torch.manual_seed(0)
    cfg = tiny_config(preset_name)
    save_checkpoint(path, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    return path


@pytest.fixture
def tiny_checkpoint(tmp_path: Path) -> Path:
    """A tiny untrained EgoNeMo with a frequency head."""
    return save_tiny_checkpoint(tmp_path / "tiny.pt")


@pytest.fixture
def keep_figures(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """The figures ``egonemo plot`` saves, kept open for the test to inspect."""
    from egonemo.commands import plot as plot_command

    figures: list[Figure] = []
    real_save = plot_command._save

    def keep(fig: Figure, out: Path, fmt: str, dpi: int) -> None:
        figures.append(fig)
        real_save(fig, out, fmt, dpi)

    monkeypatch.setattr(plot_command, "_save", keep)
    return figures


@pytest.fixture
def scan_file(tmp_path: Path) -> Path:
    floor, walls = _corridor_scan(np.random.default_rng(1))
    path = tmp_path / "scan.npy"
    np.save(path, np.concatenate([floor, walls]))
    return path


def test_cli_motion_map_takes_set_and_draws_weight_times_frequency(
    tiny_checkpoint: Path,
    scan_file: Path,
    tmp_path: Path,
    keep_figures: list[Figure],
    capsys: pytest.CaptureFixture[str],
) -> None:
    from egonemo.cli import main
    from egonemo.model.estimator import MoDEstimator

    out = tmp_path / "map.png"
    args = ["plot", "motion-map", "--checkpoint", str(tiny_checkpoint), "--scan", str(scan_file)]
    assert main([*args, "--set", "cell_m=2", "--device", "cpu", "--out", str(out)]) == 0
    assert "cell_m: 2.0" in capsys.readouterr().out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax = keep_figures[0].axes[0]
    quiver = _quiver(ax)
    xy, alpha = np.asarray(quiver.get_offsets()), quiver.get_facecolors()[:, 3]
    assert len(xy) > 0
    np.testing.assert_allclose(np.mod(xy + 1.0, 2.0), 0.0, atol=1e-9)  # 2 m cell centres
    # Each arrow's opacity is one of its cell's weights times the cell's frequency score.
    field = MoDEstimator.from_checkpoint(tiny_checkpoint, device="cpu").estimate(np.load(scan_file))
    score = plots.grid_values_at(field.frequency_map().numpy(), xy)
    weights = field.query(xy).to_numpy().weights  # (A, K)
    ratio = alpha / (score / field.frequency_map().numpy().max())
    assert np.all(np.abs(weights - ratio[:, None]).min(axis=1) < 1e-5)
    assert any(isinstance(c, PathCollection) for c in ax.collections)  # the scan


def test_cli_motion_map_without_a_frequency_head_draws_only_what_the_scan_saw(
    tmp_path: Path, keep_figures: list[Figure]
) -> None:
    from egonemo.cli import main
    from egonemo.data.visibility import visibility_mask
    from egonemo.model.estimator import MoDEstimator

    checkpoint = save_tiny_checkpoint(tmp_path / "motion.pt", "motion")
    floor, walls = _corridor_scan(np.random.default_rng(2))
    scan = np.concatenate([floor, walls])
    scan = scan[scan[:, 0] < 0]  # the sensor saw only behind it
    np.save(tmp_path / "half.npy", scan)
    args = ["plot", "motion-map", "--checkpoint", str(checkpoint), "--device", "cpu"]
    out = tmp_path / "m.svg"
    assert main([*args, "--scan", str(tmp_path / "half.npy"), "--out", str(out)]) == 0
    ax = keep_figures[0].axes[0]
    quiver = _quiver(ax)
    xy = np.asarray(quiver.get_offsets())
    assert len(xy) > 0 and np.all(xy[:, 0] < 0)
    assert np.all(plots.grid_values_at(visibility_mask(scan), xy) == 1.0)
    field = MoDEstimator.from_checkpoint(checkpoint, device="cpu").estimate(scan)
    weights = field.query(xy).to_numpy().weights  # (A, K); opacity = one of them
    assert np.all(np.abs(weights - quiver.get_facecolors()[:, 3, None]).min(axis=1) < 1e-5)
    assert "no arrow where the scan saw nothing" in " ".join(t.get_text() for t in ax.texts)
    assert out.read_text().lstrip().startswith("<?xml")


def test_cli_plot_print_config_and_unknown_key(
    scan_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from egonemo.cli import main

    with pytest.raises(SystemExit) as done:
        main(["plot", "lidar", "--scan", str(scan_file), "--set", "dpi=80", "--print-config"])
    assert done.value.code == 0
    printed = capsys.readouterr().out
    assert "dpi: 80" in printed and "# Frequency score below which" in printed
    assert main(["plot", "lidar", "--scan", str(scan_file), "--set", "cel_m=2"]) == 2
    assert "unknown key 'cel_m'" in capsys.readouterr().err


def _plot_args(kind: str, scan: Path, missing: Path) -> list[str]:
    """Arguments of ``egonemo plot KIND`` whose inputs (but ``scan``) do not exist: an output
    error must come before anything is read."""
    m = str(missing)
    return {
        "motion-map": ["motion-map", "--checkpoint", m, "--scan", str(scan)],
        "lidar": ["lidar", "--scan", str(scan)],
        "scene": ["scene", m, "seq"],
        "training": ["training", m],
        "predictions": ["predictions", "--checkpoint", m, "--data", m, "--seq", "seq"],
    }[kind]


PLOT_KINDS = ["motion-map", "lidar", "scene", "training", "predictions"]


@pytest.mark.parametrize("kind", PLOT_KINDS)
def test_cli_plot_refuses_an_unknown_suffix_before_any_work(
    kind: str, scan_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from egonemo.cli import main

    out = tmp_path / "new" / "map.xyz"
    args = ["plot", *_plot_args(kind, scan_file, tmp_path / "missing"), "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("egonemo plot: error: ") and "suffix .xyz" in err
    assert ".png, .pdf, .svg" in err and len(err.strip().splitlines()) == 1
    assert not out.parent.exists()


@pytest.mark.parametrize("kind", PLOT_KINDS)
def test_cli_plot_never_replaces_a_read_only_file(
    kind: str, scan_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from egonemo.cli import main

    out = tmp_path / "map.png"
    out.write_bytes(b"precious")
    out.chmod(0o444)
    args = ["plot", *_plot_args(kind, scan_file, tmp_path / "missing"), "--out", str(out)]
    assert main(args) == 2
    assert "read-only" in capsys.readouterr().err
    assert out.read_bytes() == b"precious" and stat.S_IMODE(out.stat().st_mode) == 0o444
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".map.png")] == []
