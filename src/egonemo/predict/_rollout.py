"""Pieces shared by the predictors: input checking, the result record, field support."""

from __future__ import annotations

import math
import numbers
from typing import Literal, NamedTuple

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from egonemo.field import MoDField


def step_count(name: str, value: object) -> int:
    """``value`` as an int ≥ 1: an int or an integral float (``12.0``); ValueError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    as_float = float(value)
    if not (math.isfinite(as_float) and as_float.is_integer() and as_float >= 1):
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    return int(as_float)


Fallback = Literal["constant_velocity", "stop", "end"]
"""What a rollout does where the map gives no usable mode: keep its velocity, stand still, or
end (positions NaN from that step on, as the reference CLiFF-LHMP stops predicting)."""

FALLBACKS: tuple[str, ...] = ("constant_velocity", "stop", "end")


class Rollouts(NamedTuple):
    """Predicted futures of P pedestrians, k rollouts each, H steps of ``dt_s``."""

    xy: Tensor
    """(P, k, H, 2) positions at steps 1..H (NaN after a rollout ended)."""
    speed_mps: Tensor
    """(P, k, H) speed used to move on from each position."""
    heading_rad: Tensor
    """(P, k, H) heading used to move on from each position, in [0, 2π)."""
    fallback: Tensor
    """(P, k, H) bool: the map gave no usable mode at that position (outside its support,
    or no component above the weight threshold), so the fallback rule applied."""


def as_observed(observed_xy: npt.ArrayLike | Tensor) -> Tensor:
    """Check and convert NaN-padded histories to a floating tensor ``(P, T_obs, 2)``."""
    t = observed_xy if isinstance(observed_xy, Tensor) else torch.as_tensor(np.asarray(observed_xy))
    if not t.is_floating_point():
        t = t.to(torch.float64)
    if t.ndim != 3 or t.shape[2] != 2 or t.shape[1] < 1:
        raise ValueError(
            f"observed_xy must be (P, T_obs >= 1, 2) positions in metres, got {tuple(t.shape)}"
        )
    last_missing = ~torch.isfinite(t[:, -1]).all(-1)
    if bool(last_missing.any()):
        bad = torch.nonzero(last_missing).flatten()[:10].tolist()
        raise ValueError(
            "observed_xy[:, -1] is the current position and must be finite; "
            f"pedestrians {bad} have NaN there (pad missing steps at the start only)"
        )
    return t


def check_common(dt_s: float, horizon: int, k: int, fallback: str) -> None:
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    if horizon < 1 or k < 1:
        raise ValueError(f"horizon and k must be >= 1, got horizon={horizon}, k={k}")
    if fallback not in FALLBACKS:
        raise ValueError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")


def field_support(field: MoDField, xy: Tensor) -> Tensor:
    """``(B,)`` bool tensor on ``xy``'s device: where ``field`` has support."""
    inside = field.contains(xy)
    if isinstance(inside, Tensor):
        return inside.to(device=xy.device, dtype=torch.bool)
    return torch.as_tensor(np.asarray(inside, dtype=bool), device=xy.device)


def f64(t: Tensor) -> np.ndarray:
    """A tensor as a contiguous float64 array on the CPU (what the numba kernels take)."""
    return np.ascontiguousarray(t.detach().cpu().numpy(), dtype=np.float64)


def mixture_arrays(
    field: MoDField, xy: np.ndarray, dtype: torch.dtype, query_outside: bool = False
) -> tuple[np.ndarray, ...]:
    """The map's mixtures at ``xy (B, 2)`` as float64 arrays for a numba step:
    ``(log_weights, mean_speed, mean_heading, std_speed, std_heading, rho)``, each ``(B, K)``,
    and the support ``(B,)`` (all True with ``query_outside``). Uses the field's
    ``query_arrays`` fast path when it has one (see ``LidarMoDField``)."""
    fast = getattr(field, "query_arrays", None)
    params = fast(xy) if fast is not None else None
    if params is not None:
        support = np.ones(len(xy), dtype=bool) if query_outside else field.contains(xy)
        return (*params, np.asarray(support, dtype=bool))
    query_xy = torch.as_tensor(xy.copy(), dtype=dtype)
    mix = field.query(query_xy)
    support = (
        np.ones(len(xy), dtype=bool) if query_outside else field_support(field, query_xy).numpy()
    )
    return (*(f64(p) for p in mix.parameters()), support)


def to_output(result: Tensor, like: npt.ArrayLike | Tensor) -> np.ndarray | Tensor:
    """A tensor when the input was a tensor, else a float64 numpy array."""
    if isinstance(like, Tensor):
        return result
    return np.asarray(result.detach().cpu().numpy(), dtype=float)
