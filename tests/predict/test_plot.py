"""The predictions plot: what is drawn is checked, not just that it runs."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from egonemo.plots import mode_arrows
from egonemo.predict import GridField, predict_trajectories
from egonemo.predict.plot import plot_predictions

from .helpers import DT, diag_mixture, straight_walker


def _field():
    return GridField.uniform(diag_mixture([0.7, 0.3], [1.0, 0.5], [0.0, math.pi]), 5.0)


def test_map_arrows_one_per_cell_and_mode_with_weight_as_opacity():
    xy, speed, heading, weight = mode_arrows(_field(), (-5, 5, -5, 5), cell_m=2.0)
    assert len(xy) == 2 * 25  # 5 x 5 cells, two modes each
    assert sorted(set(np.round(speed, 6))) == [0.5, 1.0]
    assert sorted(set(np.round(weight, 6))) == [0.3, 0.7]
    assert set(np.round(heading, 6)) == {0.0, round(math.pi, 6)}
    # Cells outside the support get no arrow.
    assert len(mode_arrows(_field(), (20, 30, 20, 30))[0]) == 0


def test_plot_draws_each_trajectory_and_the_map():
    obs = np.stack([straight_walker(1.0, 0.0, start=(-3, 0)), straight_walker(1.0, 0.3)])
    pred = predict_trajectories(_field(), obs, DT, 6, 2)
    future = pred[:, 0] + 0.1
    fig, ax = plt.subplots()
    plot_predictions(ax, _field(), obs, pred, future, extent=(-5, 5, -5, 5), cell_m=2.0)
    assert len(ax.lines) == 2 * (1 + 1 + 2)  # observed, true, k predicted per pedestrian
    (quiver,) = ax.collections
    alphas = np.sort(quiver.get_facecolors()[:, 3])
    np.testing.assert_allclose(alphas, np.sort(np.tile([0.7, 0.3], 25)), atol=1e-6)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["observed", "true future", "predicted"]
    plt.close(fig)
