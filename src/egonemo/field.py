"""The map-of-dynamics interface: anything that answers "how do people move at (x, y)?".

EgoNeMo's estimate from one scan, a CLiFF-map CSV and a NeMo-map model are all MoDFields, so
the trajectory predictor, the evaluation and the plots run on every kind of map. Positions are
2D in the frame the field was built in (the base frame of the scan for EgoNeMo).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
import torch

from egonemo.mixture import SWGMM


def mixture_log_prob(
    mix: SWGMM, speed: npt.ArrayLike, heading: npt.ArrayLike, heading_std_rad: float | None = None
) -> np.ndarray:
    """``mix.log_prob`` evaluated in float64 without gradients, as a numpy array.

    What a field's ``log_prob`` returns once it has queried its mixtures.
    """
    with torch.no_grad():
        m = mix.to(dtype=torch.float64)
        s = torch.as_tensor(np.asarray(speed, dtype=np.float64), device=m.device)
        a = torch.as_tensor(np.asarray(heading, dtype=np.float64), device=m.device)
        return np.asarray(m.log_prob(s, a, heading_std_rad).cpu().numpy(), dtype=np.float64)


@runtime_checkable
class MoDField(Protocol):
    """A continuous map of dynamics."""

    def query(self, xy: npt.ArrayLike) -> SWGMM:
        """Mixtures at positions ``(M, 2)``, as an SWGMM with batch shape ``(M,)``."""
        ...

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        """Log density ``(M,)`` of velocities (m/s, rad) observed at positions ``(M, 2)``."""
        ...

    def contains(self, xy: npt.ArrayLike) -> np.ndarray:
        """``(M,)`` bool: where the field has support (inside the crop, near a CLiFF location)."""
        ...
