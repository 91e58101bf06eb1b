"""The position-agnostic reference: one SWGMM for every position, fitted to training motion.

It knows how fast and in which directions people walk overall, but nothing about where; a
map of dynamics is only useful where it beats this (the paper's ablations all do). It is a
:class:`~egonemo.field.MoDField`, so the evaluation and the predictor run on it unchanged.
The fit maximises the likelihood by Adam through :meth:`SWGMM.from_raw`, the same
parametrisation the motion head trains with (EM for a correlated wrapped mixture has no closed
M-step for ρ, so gradient ascent is the simpler honest choice here).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import torch

from egonemo.field import mixture_log_prob
from egonemo.mixture import SWGMM, check_query_shapes


def fit_swgmm(
    speed_mps: npt.ArrayLike,
    heading_rad: npt.ArrayLike,
    num_components: int = 3,
    steps: int = 400,
    learning_rate: float = 0.05,
    seed: int = 0,
) -> SWGMM:
    """Maximum-likelihood SWGMM (batch shape ``()``) of velocity samples ``(N,)`` (float64)."""
    s = torch.as_tensor(np.asarray(speed_mps, dtype=np.float64))
    a = torch.as_tensor(np.asarray(heading_rad, dtype=np.float64))
    if s.ndim != 1 or s.shape != a.shape or len(s) == 0:
        raise ValueError(
            f"need equal-length 1-D speed and heading samples, got {s.shape}, {a.shape}"
        )
    gen = torch.Generator().manual_seed(seed)
    init = SWGMM.raw_bias_init(num_components, mean_speed_mps=max(float(s.mean()), 0.1))
    raw = init.to(torch.float64) + 0.1 * torch.randn(init.shape, generator=gen, dtype=torch.float64)
    raw.requires_grad_()
    optim = torch.optim.Adam([raw], lr=learning_rate)
    for _ in range(steps):
        optim.zero_grad()
        loss = -SWGMM.from_raw(raw, num_components).log_prob(s, a).mean()
        loss.backward()  # type: ignore[no-untyped-call]
        optim.step()
    return SWGMM.from_raw(raw.detach(), num_components)


class ConstantField:
    """A :class:`~egonemo.field.MoDField` with the same mixture everywhere."""

    def __init__(self, mixture: SWGMM) -> None:
        if mixture.batch_shape != ():
            raise ValueError(f"need one mixture (batch shape ()), got {tuple(mixture.batch_shape)}")
        self.mixture = mixture

    def query(self, xy: npt.ArrayLike) -> SWGMM:
        m = len(np.asarray(xy).reshape(-1, 2))
        return self.mixture.expand(m)

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        check_query_shapes(xy, speed, heading)
        return mixture_log_prob(self.mixture.reshape(1), speed, heading, heading_std_rad)

    def contains(self, xy: npt.ArrayLike) -> np.ndarray:
        return np.ones(len(np.asarray(xy).reshape(-1, 2)), dtype=bool)
