"""Test-time rotations: one scan read under R turns about the sensor, its maps averaged.

The network is trained on scans turned by random yaws (:mod:`egonemo.model.augment`) but is
not exactly equivariant to them: the pillar grid is axis-aligned, so a turned scan falls into
other pillars, and the learned filters are not rotation-symmetric. Its maps of one scan under
different turns therefore differ, and their average is a better-calibrated map than any one of
them (an ensemble whose members cost nothing to train). With R = 8 the moving-sample NLL of
the packaged model on held-out families drops by 0.09 nat (docs/model.md, "Test-time
rotations"). The paper reads each scan once; this is a deviation from it, off by default
(``MoDEstimator(..., rotations=1)``).

Member k encodes the scan turned by a_k = 2πk/R. At a base-frame position p it answers its
mixture at R(a_k)·p with every heading turned back by a_k; the ensemble is the equal-weight
mixture of the members, R·K components. Within 10 m of the sensor every member's crop holds p;
towards the crop's corners some turned members would read beyond their own crop (their border
features), so a position is averaged over the members whose crop holds it (the unturned member
holds every position of the base crop; beyond it all members answer, each with its padding).
Because the turns form a group, the ensemble is equivariant to turns by multiples of 2π/R.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from egonemo.config import ConfigError
from egonemo.field import mixture_log_prob
from egonemo.geometry import rotation_z
from egonemo.mixture import SWGMM, check_query_shapes
from egonemo.model.augment import rotate_xy
from egonemo.model.bev import BEVGrid

if TYPE_CHECKING:
    from egonemo.model.estimator import LidarMoDField

LOG_ZERO = -1e30
"""The log-weight of a member left out at a position: exp gives exactly 0, and unlike −inf it
gives no NaN where a weight multiplies its own logarithm."""


def rotation_angles(rotations: int) -> list[float]:
    """The R turns of a test-time ensemble, ``2πk/R`` for k = 0…R−1, radians; a
    :class:`~egonemo.config.ConfigError` (a ValueError) unless R is an integer >= 1."""
    if isinstance(rotations, bool) or not isinstance(rotations, int) or rotations < 1:
        raise ConfigError(f"rotations must be an integer >= 1, got {rotations!r}")
    return [2.0 * math.pi * k / rotations for k in range(rotations)]


def rotate_cloud(points: Tensor, angle_rad: float) -> Tensor:
    """A cloud ``(N, 3|4)`` turned by ``angle_rad`` about the sensor's z (other columns kept)."""
    out = points.clone()
    out[:, :2] = rotate_xy(points[:, :2], angle_rad)
    return out


class RotationEnsembleField:
    """The map of one scan as the average of its maps under R turns (module docstring).

    A :class:`~egonemo.field.MoDField` with the same methods as
    :class:`~egonemo.model.estimator.LidarMoDField`; its mixtures have R·K components.
    """

    def __init__(self, angles: Sequence[float], members: Sequence[LidarMoDField]) -> None:
        """``members[k]``: the field of the scan turned by ``angles[k]`` (radians)."""
        if len(angles) != len(members) or not members:
            raise ValueError("give one member field per angle, at least one")
        self.angles = [float(a) for a in angles]
        self.members = list(members)
        self.grid: BEVGrid = members[0].grid
        self.device = members[0].bev.device
        self._frequency: Tensor | None = None

    # ------------------------------------------------------------------ where each member answers

    def _member_positions(self, xy: np.ndarray) -> list[np.ndarray]:
        """``xy (M, 2)`` in each member's turned frame."""
        return [xy @ rotation_z(a)[:2, :2].T for a in self.angles]

    def _log_shares(self, local: list[np.ndarray]) -> np.ndarray:
        """``(R, M)`` log of each member's share at each position: 1/n over the n members whose
        crop holds it, :data:`LOG_ZERO` for the others (all members where none holds it)."""
        inside = np.stack([self.members[0].contains(p) for p in local])  # (R, M)
        inside[:, ~inside.any(axis=0)] = True
        count = inside.sum(axis=0)
        return np.where(inside, -np.log(count)[None, :], LOG_ZERO)

    # ------------------------------------------------------------------ the MoDField interface

    def query_arrays(self, xy: np.ndarray) -> tuple[np.ndarray, ...]:
        """The mixtures at ``xy (M, 2)`` as float64 ``(M, R·K)`` arrays (log-weights, mean
        speeds, mean headings, speed and heading stds, correlations), the members' components
        side by side; the trajectory predictor's fast path."""
        pos = np.asarray(xy, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise ValueError(f"xy must be (M, 2), got {pos.shape}")
        local = self._member_positions(pos)
        shares = self._log_shares(local)
        parts: list[list[np.ndarray]] = [[] for _ in range(6)]
        for k, (angle, member, p) in enumerate(zip(self.angles, self.members, local, strict=True)):
            arrays = member.query_arrays(p)
            if arrays is None:  # off the CPU: the member's own forward
                arrays = tuple(t.double().cpu().numpy() for t in member.query(p).parameters())
            lw, speed, heading, std_speed, std_heading, rho = arrays
            parts[0].append(lw + shares[k][:, None])
            parts[2].append(np.mod(heading - angle, 2.0 * np.pi))
            for i, value in ((1, speed), (3, std_speed), (4, std_heading), (5, rho)):
                parts[i].append(value)
        return tuple(np.concatenate(p, axis=1) for p in parts)

    @torch.no_grad()
    def query(self, xy: npt.ArrayLike | Tensor) -> SWGMM:
        """Mixtures with batch shape ``(M,)`` and R·K components at positions ``xy (M, 2)``."""
        pos = np.asarray(xy.cpu() if isinstance(xy, Tensor) else xy, dtype=np.float64)
        lw, speed, heading, std_speed, std_heading, rho = (
            torch.from_numpy(a).float().to(self.device) for a in self.query_arrays(pos)
        )
        return SWGMM.from_parameters(lw, speed, heading, std_speed, std_heading, rho)

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        """Log density ``(M,)`` (float64) of velocities (m/s, rad) observed at ``xy (M, 2)``."""
        check_query_shapes(xy, speed, heading)
        return mixture_log_prob(self.query(xy), speed, heading, heading_std_rad)

    def contains(self, xy: npt.ArrayLike) -> np.ndarray:
        """``(M,)`` bool: inside the crop of the unturned scan."""
        return self.members[0].contains(xy)

    def frequency(self, xy: npt.ArrayLike) -> np.ndarray:
        """Frequency score ``(M,)`` in [0, 1] at ``xy (M, 2)``: the members' scores, averaged
        with the same shares as the mixtures."""
        pos = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        local = self._member_positions(pos)
        shares = np.exp(self._log_shares(local))
        scores = np.stack([m.frequency(p) for m, p in zip(self.members, local, strict=True)])
        return np.asarray((shares * scores).sum(axis=0), dtype=np.float64)

    def frequency_map(self) -> Tensor:
        """``(H, W)`` frequency scores at the BEV grid's cell centres, indexed ``[iy, ix]``."""
        if self._frequency is None:
            centres = self.grid.centres_xy().reshape(-1, 2).double().numpy()
            n = self.grid.num_cells
            scores = torch.from_numpy(self.frequency(centres)).float().reshape(n, n)
            self._frequency = scores.to(self.device)
        return self._frequency
