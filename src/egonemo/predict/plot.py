"""Predicted trajectories over the motion map: observed, true and predicted futures.

:func:`plot_predictions` draws on a given Axes (the caller owns the figure): the map as one
arrow per grid cell and mode (length ∝ speed, colour = heading on the cyclic colormap of
:func:`egonemo.plots.plot_motion_map`, opacity = weight; cells outside the map's support are
left empty), then per pedestrian the observed
history (black, dots), the true future (dashed blue) and each predicted rollout (orange; the
first rollout, from the heaviest mode, drawn thicker).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes

from egonemo.field import MoDField
from egonemo.plots import draw_mode_arrows


def plot_predictions(
    ax: Axes,
    field: MoDField | None,
    observed_xy: npt.ArrayLike,
    predicted_xy: npt.ArrayLike,
    future_xy: npt.ArrayLike | None = None,
    *,
    extent: tuple[float, float, float, float] | None = None,
    cell_m: float = 1.0,
    min_weight: float = 0.05,
    cmap: str = "hsv",
    arrow_scale_m_per_mps: float = 0.5,
) -> Axes:
    """Draw predictions of P pedestrians, over the map when ``field`` is given.

    Args:
        ax: where to draw.
        field: the map the predictions were made on (None: trajectories only).
        observed_xy: ``(P, T_obs, 2)`` observed positions (NaN-padded at the start).
        predicted_xy: ``(P, k, H, 2)`` predicted positions.
        future_xy: ``(P, H_f, 2)`` true future positions (NaN-padded), optional.
        extent: ``(x_min, x_max, y_min, y_max)`` of the map arrows and the view; default:
            the trajectories' bounding box with 1 m margin.
        cell_m: spacing of the map arrows, metres.
        min_weight: components at or below this weight get no arrow.
        cmap: a cyclic colormap for headings (``hsv``; ``twilight`` is pale near 0 rad).
        arrow_scale_m_per_mps: arrow length per m/s of mode speed.
    """
    obs = np.asarray(observed_xy, dtype=float)
    pred = np.asarray(predicted_xy, dtype=float)
    fut = None if future_xy is None else np.asarray(future_xy, dtype=float)
    if obs.ndim != 3 or pred.ndim != 4 or pred.shape[0] != obs.shape[0]:
        raise ValueError(
            f"expected observed (P, T, 2) and predicted (P, k, H, 2), got {obs.shape}, {pred.shape}"
        )
    if extent is None:
        stacked = [obs.reshape(-1, 2), pred.reshape(-1, 2)]
        if fut is not None:
            stacked.append(fut.reshape(-1, 2))
        pts = np.concatenate(stacked)
        pts = pts[np.isfinite(pts).all(-1)]
        lo, hi = pts.min(0) - 1.0, pts.max(0) + 1.0
        extent = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))

    if field is not None:
        draw_mode_arrows(ax, field, extent, cell_m, min_weight, arrow_scale_m_per_mps)

    for p in range(obs.shape[0]):
        label = p == 0
        ax.plot(*obs[p].T, "k.-", lw=1.5, ms=4, zorder=4, label="observed" if label else None)
        start = obs[p, -1]
        if fut is not None:
            path = np.vstack([start, fut[p]])
            ax.plot(*path.T, "--", color="tab:blue", lw=1.5, zorder=3,
                    label="true future" if label else None)  # fmt: skip
        for j in range(pred.shape[1]):
            path = np.vstack([start, pred[p, j]])
            ax.plot(
                *path.T,
                "-",
                color="tab:orange",
                lw=2.0 if j == 0 else 1.0,
                alpha=1.0 if j == 0 else 0.7,
                zorder=2,
                label="predicted" if label and j == 0 else None,
            )
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize="small")
    return ax
