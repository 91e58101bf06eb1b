"""Hand-made mixtures and fields shared by the prediction tests."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from egonemo.mixture import SWGMM
from egonemo.predict import GridField

DT = 1.0 / 3.0


def diag_mixture(
    weights: Sequence[float],
    speeds_mps: Sequence[float],
    headings_rad: Sequence[float],
    speed_std_mps: float = 0.2,
    heading_std_rad: float = 0.3,
) -> SWGMM:
    """A K-component mixture with batch shape () and diagonal covariances."""
    k = len(weights)
    cov = torch.zeros(k, 2, 2, dtype=torch.float64)
    cov[:, 0, 0] = speed_std_mps**2
    cov[:, 1, 1] = heading_std_rad**2
    return SWGMM(
        torch.tensor(weights, dtype=torch.float64),
        torch.tensor(speeds_mps, dtype=torch.float64),
        torch.tensor(headings_rad, dtype=torch.float64),
        cov,
    )


def uniform_field(mix: SWGMM, half_extent_m: float = 100.0) -> GridField:
    return GridField.uniform(mix, half_extent_m)


def straight_walker(
    speed_mps: float, heading_rad: float, steps: int = 7, start=(0.0, 0.0), dt_s: float = DT
) -> np.ndarray:
    """(T, 2) positions of a straight walk ending at ``start`` + the walked distance."""
    n = np.arange(steps)
    d = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    return np.asarray(start) + (n * speed_mps * dt_s)[:, None] * d
