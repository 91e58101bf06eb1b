from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
import torch

from egonemo.mixture import SWGMM
from egonemo.model.evaluation import NEMO_MAP_LOG_PROB_FLOOR, cell_averaged_nll, paper_nll


def test_mean_of_cell_means_by_hand() -> None:
    xy = [
        [0.1, 0.1],  # cell A (0 ≤ x, y < 0.5): NLLs 1 and 3 → mean 2
        [0.4, 0.2],
        [-5.0, -5.0],  # cell B, the region's first cell (the edge −5 is inside): NLL 4
        [5.0, 0.0],  # outside: the region is [−5, 5)
        [0.0, 7.0],  # outside
    ]
    nll = [1.0, 3.0, 4.0, 100.0, 100.0]
    result = cell_averaged_nll(xy, nll)
    assert result.value == pytest.approx((2.0 + 4.0) / 2)  # a plain mean would give 8/3
    assert (result.num_cells, result.num_samples) == (2, 3)


def test_region_and_cell_size_are_parameters() -> None:
    xy = [[0.1, 0.1], [0.9, 0.9], [1.6, 0.0]]
    nll = [1.0, 2.0, 6.0]
    assert cell_averaged_nll(xy, nll, region_m=2.0, cell_m=1.0).value == pytest.approx(1.5)
    assert cell_averaged_nll(xy, nll, region_m=4.0, cell_m=1.0).value == pytest.approx(
        (1.5 + 6.0) / 2
    )


def test_empty_region_is_nan_and_shapes_are_checked() -> None:
    assert math.isnan(cell_averaged_nll(np.zeros((0, 2)), np.zeros(0)).value)
    with pytest.raises(ValueError, match="need xy"):
        cell_averaged_nll(np.zeros((3, 2)), np.zeros(2))


class _ConstantField:
    """One mixture everywhere: a unit-speed component heading along +x."""

    mix = SWGMM(
        weights=[[1.0]],
        mean_speed=[[1.0]],
        mean_heading=[[0.0]],
        cov=[[[[0.04, 0.0], [0.0, 0.01]]]],
    )

    def query(self, xy: npt.ArrayLike) -> SWGMM:
        return self.mix[torch.zeros(len(np.asarray(xy)), dtype=torch.long)]

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        m = self.query(xy)
        return m.log_prob(np.asarray(speed), np.asarray(heading), heading_std_rad).numpy()

    def contains(self, xy: npt.ArrayLike) -> np.ndarray:
        return np.ones(len(np.asarray(xy)), dtype=bool)


def test_paper_nll_both_variants_and_the_floor() -> None:
    field = _ConstantField()
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [2.0, 2.0]])
    speed = np.array([1.0, 1.2, 1.0])
    heading = np.array([0.0, 0.1, math.pi])  # the last one walks the wrong way

    def log_n(x: float, sd: float) -> float:
        return -0.5 * (x / sd) ** 2 - math.log(sd * math.sqrt(2 * math.pi))

    def nll(ds: float, da: float, sd_a: float) -> float:
        # Residual windings ±2π are ≥ 2π − |da| away: add them too, for the 20° case.
        dens = sum(math.exp(log_n(ds, 0.2) + log_n(da + k * 2 * math.pi, sd_a)) for k in (-1, 0, 1))
        return -math.log(dens) if dens > 0 else math.inf

    out = paper_nll(field, xy, speed, heading)
    cell0 = (nll(0, 0, 0.1) + nll(0.2, 0.1, 0.1)) / 2
    # The wrong-way sample is 31 σ off: its density is ~1e-210, an NLL of ~490.
    assert out.nll.value == pytest.approx((cell0 + nll(0, math.pi, 0.1)) / 2, rel=1e-6)
    sd20 = math.radians(20)
    cell0_20 = (nll(0, 0, sd20) + nll(0.2, 0.1, sd20)) / 2
    assert out.nll_fixed_heading.value == pytest.approx(
        (cell0_20 + nll(0, -math.pi, sd20)) / 2, rel=1e-6
    )
    floored = paper_nll(field, xy, speed, heading, floor_log_prob=NEMO_MAP_LOG_PROB_FLOOR)
    assert floored.nll.value == pytest.approx((cell0 + -math.log(1e-12)) / 2, rel=1e-6)
