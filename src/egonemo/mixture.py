"""The semi-wrapped Gaussian mixture (SWGMM) over walking velocity (speed m/s, heading rad).

Each component is a bivariate normal over (speed, heading) whose heading axis is wrapped onto
the circle by summing shifted copies ("windings") of the density (Roy et al., 2016):

    p(ρ, θ) = Σ_k w_k Σ_{l ∈ L} N([ρ, θ + 2πl]; μ_k, Σ_k),   θ ∈ [0, 2π), ρ ∈ ℝ.

Speed is a plain Gaussian (not truncated at 0), as in CLiFF-map and NeMo-map. Here the
heading residual to each component mean is first wrapped to [-π, π) and the windings shift
that residual by 2πl; with the default L = {-1, 0, 1} these are the three nearest copies, each
distinct. (NeMo-map's legacy loss shifted the angle and then re-wrapped, which made the three
copies identical and tripled the density; that is the bug this module does not repeat.)

Parameters are stored as speed std, heading std and correlation, so Σ is positive-definite by
construction and the log density is evaluated in a whitened form that stays finite for tiny
variances and |ρ| → 1. All tensors share leading "batch" dimensions ``(...)``; components are
the last axis ``K``. numpy arrays are accepted anywhere and become tensors.

There is no torch.distributions class for a wrapped, correlated mixture, so it is written here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

TWO_PI = 2.0 * math.pi
_LOG_2PI = math.log(TWO_PI)

#: Raw values per component, in this order, for :meth:`SWGMM.from_raw`.
RAW_FIELDS = ("logit", "speed", "heading", "log_var_speed", "log_var_heading", "correlation")
RAW_PER_COMPONENT = len(RAW_FIELDS)

TensorLike = Tensor | npt.ArrayLike


class Modes(NamedTuple):
    """Component means with their weights, each ``(..., K)``, sorted by weight (largest first)."""

    weights: Tensor
    speed_mps: Tensor
    heading_rad: Tensor


class SWGMMArrays(NamedTuple):
    """A mixture's parameters as float64 numpy arrays."""

    weights: np.ndarray
    """(..., K) mixture weights."""
    mean_speed_mps: np.ndarray
    """(..., K) mean speeds."""
    mean_heading_rad: np.ndarray
    """(..., K) mean headings in [0, 2π)."""
    cov: np.ndarray
    """(..., K, 2, 2) covariances over (speed, heading)."""


def _as_tensor(value: TensorLike, like: Tensor | None = None) -> Tensor:
    if isinstance(value, Tensor):
        return value if like is None else value.to(device=like.device)
    array = np.asarray(value)
    tensor = torch.as_tensor(array)
    if not tensor.is_floating_point():
        tensor = tensor.to(torch.get_default_dtype())
    if like is not None:
        tensor = tensor.to(device=like.device, dtype=like.dtype)
    return tensor


def wrap_heading(angle_rad: Tensor) -> Tensor:
    """Wrap to [0, 2π) (differentiable almost everywhere)."""
    wrapped = torch.remainder(angle_rad, TWO_PI)
    return torch.where(wrapped >= TWO_PI, torch.zeros_like(wrapped), wrapped)


def wrap_residual(angle_rad: Tensor) -> Tensor:
    """Wrap to [-π, π)."""
    return torch.remainder(angle_rad + math.pi, TWO_PI) - math.pi


def _log_normal_2d(
    d_speed: Tensor, d_heading: Tensor, std_speed: Tensor, std_heading: Tensor, rho: Tensor
) -> Tensor:
    """log N of residuals under a correlated bivariate normal, in whitened form.

    With u₁ = d_s/σ_s and u₂ = (d_a/σ_a − ρ u₁)/√(1−ρ²), the Mahalanobis term is u₁² + u₂²
    and no subtraction of large numbers happens even for |ρ| close to 1. The whitened residuals
    are clamped below √(float max)/2, so a residual that overflows (a speed of 1e300 m/s against
    a narrow component) gives a log density near -inf instead of NaN from ``0·inf``.
    """
    limit = math.sqrt(torch.finfo(d_speed.dtype).max) / 2
    one_minus_rho2 = (1.0 - rho) * (1.0 + rho)
    u1 = (d_speed / std_speed).clamp(-limit, limit)
    u2 = ((d_heading / std_heading).clamp(-limit, limit) - rho * u1) / torch.sqrt(one_minus_rho2)
    return (
        -0.5 * (u1 * u1 + u2 * u2)
        - _LOG_2PI
        - torch.log(std_speed)
        - torch.log(std_heading)
        - 0.5 * torch.log(one_minus_rho2)
    )


class SWGMM:
    """Semi-wrapped Gaussian mixture over (speed m/s, heading rad), batched over ``(...)``.

    Args:
        weights: (..., K) non-negative, summing to 1 over K.
        mean_speed: (..., K) component mean speeds in m/s.
        mean_heading: (..., K) component mean headings in rad (wrapped to [0, 2π) here).
        cov: (..., K, 2, 2) symmetric positive-definite covariances over (speed, heading).
        windings: the 2π shifts l of the wrapped heading residual that are summed; distinct ints.
        validate: check shapes and values (turn off inside tight loops).
    """

    def __init__(
        self,
        weights: TensorLike,
        mean_speed: TensorLike,
        mean_heading: TensorLike,
        cov: TensorLike,
        *,
        windings: Sequence[int] = (-1, 0, 1),
        validate: bool = True,
    ) -> None:
        w = _as_tensor(weights)
        cov_t = _as_tensor(cov, like=w)
        if validate:
            _check_cov(cov_t, w.shape)
        std_speed = torch.sqrt(cov_t[..., 0, 0])
        std_heading = torch.sqrt(cov_t[..., 1, 1])
        rho = cov_t[..., 0, 1] / (std_speed * std_heading)
        self._init(
            torch.log(w),
            _as_tensor(mean_speed, like=w),
            _as_tensor(mean_heading, like=w),
            std_speed,
            std_heading,
            rho,
            windings,
            validate,
        )

    # ------------------------------------------------------------------ construction

    def _init(
        self,
        log_weights: Tensor,
        mean_speed: Tensor,
        mean_heading: Tensor,
        std_speed: Tensor,
        std_heading: Tensor,
        rho: Tensor,
        windings: Sequence[int],
        validate: bool,
    ) -> None:
        windings = tuple(int(shift) for shift in windings)
        if len(set(windings)) != len(windings) or not windings:
            raise ValueError(f"windings must be distinct integers, got {windings}")
        if validate:
            shape = log_weights.shape
            for name, t in (("mean_speed", mean_speed), ("mean_heading", mean_heading)):
                if t.shape != shape:
                    raise ValueError(f"{name} has shape {tuple(t.shape)}, weights {tuple(shape)}")
            if shape.numel() and not torch.allclose(
                log_weights.exp().sum(-1), torch.ones((), dtype=log_weights.dtype), atol=1e-4
            ):
                raise ValueError("weights must be non-negative and sum to 1 over the last axis")
        self.log_weights = log_weights
        """(..., K) log mixture weights."""
        self.mean_speed = mean_speed
        """(..., K) component mean speeds, m/s."""
        self.mean_heading = wrap_heading(mean_heading)
        """(..., K) component mean headings, rad in [0, 2π)."""
        self.std_speed = std_speed
        """(..., K) component speed standard deviations, m/s."""
        self.std_heading = std_heading
        """(..., K) component heading standard deviations, rad."""
        self.rho = rho
        """(..., K) speed-heading correlations in (-1, 1)."""
        self.windings = windings

    @classmethod
    def _from_parts(
        cls,
        log_weights: Tensor,
        mean_speed: Tensor,
        mean_heading: Tensor,
        std_speed: Tensor,
        std_heading: Tensor,
        rho: Tensor,
        windings: Sequence[int],
    ) -> SWGMM:
        mix = cls.__new__(cls)
        mix._init(
            log_weights, mean_speed, mean_heading, std_speed, std_heading, rho, windings, False
        )
        return mix

    @classmethod
    def from_raw(
        cls,
        raw: TensorLike,
        num_components: int | None = None,
        *,
        log_var_min: float = -10.0,
        log_var_max: float = 10.0,
        rho_scale: float = 0.99,
        windings: Sequence[int] = (-1, 0, 1),
    ) -> SWGMM:
        """A mixture from unconstrained network outputs.

        ``raw`` is ``(..., K, 6)``, or ``(..., 6K)`` with ``num_components=K``, holding per
        component the fields of :data:`RAW_FIELDS`: weight logit (softmax over K), speed
        (softplus, so the gradient never dies as with NeMo-map's ReLU), heading (wrapped to
        [0, 2π)), the two log-variances (clamped to [log_var_min, log_var_max]) and the
        correlation (``rho_scale * tanh``), which keeps Σ positive-definite.
        """
        r = _as_tensor(raw)
        if num_components is not None:
            if r.shape[-1] != RAW_PER_COMPONENT * num_components:
                raise ValueError(
                    f"raw has {r.shape[-1]} values in its last axis; expected "
                    f"{RAW_PER_COMPONENT} x {num_components} components"
                )
            r = r.reshape(*r.shape[:-1], num_components, RAW_PER_COMPONENT)
        elif r.shape[-1] != RAW_PER_COMPONENT:
            raise ValueError(
                f"raw must be (..., K, {RAW_PER_COMPONENT}) or pass num_components; "
                f"got shape {tuple(r.shape)}"
            )
        log_var_speed = r[..., 3].clamp(log_var_min, log_var_max)
        log_var_heading = r[..., 4].clamp(log_var_min, log_var_max)
        return cls._from_parts(
            log_weights=torch.log_softmax(r[..., 0], dim=-1),
            mean_speed=torch.nn.functional.softplus(r[..., 1]),
            mean_heading=r[..., 2],
            std_speed=torch.exp(0.5 * log_var_speed),
            std_heading=torch.exp(0.5 * log_var_heading),
            rho=rho_scale * torch.tanh(r[..., 5]),
            windings=windings,
        )

    @classmethod
    def from_parameters(
        cls,
        log_weights: TensorLike,
        mean_speed: TensorLike,
        mean_heading: TensorLike,
        std_speed: TensorLike,
        std_heading: TensorLike,
        rho: TensorLike,
        windings: Sequence[int] = (-1, 0, 1),
    ) -> SWGMM:
        """A mixture from its stored parametrisation, each ``(..., K)``, without validation.

        For fast paths that already produce log-weights, standard deviations and correlations
        (e.g. a compiled motion head); mean headings are wrapped to [0, 2π) here.
        """
        lw = _as_tensor(log_weights)
        return cls._from_parts(
            lw,
            _as_tensor(mean_speed, like=lw),
            _as_tensor(mean_heading, like=lw),
            _as_tensor(std_speed, like=lw),
            _as_tensor(std_heading, like=lw),
            _as_tensor(rho, like=lw),
            windings,
        )

    def parameters(self) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        """The stored parametrisation that :meth:`from_parameters` takes, each ``(..., K)``:
        log-weights, mean speeds, mean headings, speed and heading stds, correlations."""
        return (
            self.log_weights,
            self.mean_speed,
            self.mean_heading,
            self.std_speed,
            self.std_heading,
            self.rho,
        )

    @staticmethod
    def raw_bias_init(num_components: int, mean_speed_mps: float = 1.0, std: float = 0.5) -> Tensor:
        """Output-layer bias ``(6K,)`` that starts every component at a sensible place.

        Equal weights, the given mean speed, headings spread evenly around the circle (so the
        components do not start identical), both standard deviations ``std`` and no correlation.
        """
        k = torch.arange(num_components, dtype=torch.get_default_dtype())
        bias = torch.zeros(num_components, RAW_PER_COMPONENT)
        bias[:, 1] = math.log(math.expm1(mean_speed_mps))  # softplus⁻¹
        bias[:, 2] = TWO_PI * (k + 0.5) / num_components
        bias[:, 3] = bias[:, 4] = 2.0 * math.log(std)
        return bias.reshape(-1)

    @classmethod
    def from_cliff_rows(
        cls, rows: npt.ArrayLike, *, min_det: float = 0.0, windings: Sequence[int] = (-1, 0, 1)
    ) -> tuple[np.ndarray, SWGMM]:
        """Mixtures from CLiFF-map CSV rows, one mixture per distinct (x, y) location.

        Rows ``(N, ≥9)`` have the MATLAB CLiFF-map columns ``x, y, θ, ρ, c_θθ, c_θρ, c_ρθ, c_ρρ,
        w`` (covariance angle-first; further columns such as motion and observation ratio are
        ignored here). Components whose covariance is not positive-definite or has determinant
        ≤ ``min_det`` are dropped (NeMo-map's evaluation uses 1e-6) and the weights of each
        location renormalised; locations are padded to the largest K with zero-weight
        components. A location left with no component has all weights zero and log density -inf.

        Returns the locations ``(L, 2)`` in first-seen order and an SWGMM with batch shape (L,).
        """
        table = np.asarray(rows, dtype=float)
        if table.ndim != 2 or table.shape[1] < 9:
            raise ValueError(f"CLiFF rows must be (N, >=9), got shape {table.shape}")
        if not np.isfinite(table[:, :2]).all():
            raise ValueError("CLiFF rows need finite locations x, y (columns 0 and 1)")
        unique_xy, first_row, inverse = np.unique(
            table[:, :2], axis=0, return_index=True, return_inverse=True
        )
        order = np.argsort(first_row)  # locations in first-seen order
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        loc = rank[inverse.reshape(-1)]
        var_a, cov_ar, var_s = table[:, 4], 0.5 * (table[:, 5] + table[:, 6]), table[:, 7]
        valid = cliff_component_problems(table, min_det=min_det) == ""
        rows_v = np.flatnonzero(valid)
        rows_v = rows_v[np.argsort(loc[rows_v], kind="stable")]
        loc_v = loc[rows_v]
        n_loc = len(unique_xy)
        counts = np.bincount(loc_v, minlength=n_loc)
        slot = np.arange(len(rows_v)) - (np.cumsum(counts) - counts)[loc_v]
        k_max = max(1, int(counts.max(initial=0)))
        weights = np.zeros((n_loc, k_max))
        speed = np.zeros((n_loc, k_max))
        heading = np.zeros((n_loc, k_max))
        cov = np.tile(np.eye(2), (n_loc, k_max, 1, 1))
        weights[loc_v, slot] = table[rows_v, 8]
        speed[loc_v, slot] = table[rows_v, 3]
        heading[loc_v, slot] = table[rows_v, 2]
        cov[loc_v, slot, 0, 0] = var_s[rows_v]
        cov[loc_v, slot, 1, 1] = var_a[rows_v]
        cov[loc_v, slot, 0, 1] = cov[loc_v, slot, 1, 0] = cov_ar[rows_v]
        # Scaled by the largest first, so that weights near the float maximum cannot overflow.
        largest = weights.max(-1, keepdims=True)
        weights = np.divide(weights, largest, out=np.zeros_like(weights), where=largest > 0)
        totals = weights.sum(-1, keepdims=True)
        weights = np.divide(weights, totals, out=np.zeros_like(weights), where=totals > 0)
        mix = cls(weights, speed, heading, cov, windings=windings, validate=False)
        return unique_xy[order], mix

    # ------------------------------------------------------------------ views

    @property
    def weights(self) -> Tensor:
        """(..., K) mixture weights."""
        return self.log_weights.exp()

    @property
    def cov(self) -> Tensor:
        """(..., K, 2, 2) covariances over (speed, heading)."""
        var_s = self.std_speed**2
        var_a = self.std_heading**2
        c = self.rho * self.std_speed * self.std_heading
        return torch.stack([torch.stack([var_s, c], -1), torch.stack([c, var_a], -1)], -2)

    @property
    def batch_shape(self) -> torch.Size:
        """The leading shape ``(...)``."""
        return self.log_weights.shape[:-1]

    @property
    def num_components(self) -> int:
        """K."""
        return int(self.log_weights.shape[-1])

    @property
    def device(self) -> torch.device:
        return self.log_weights.device

    @property
    def dtype(self) -> torch.dtype:
        return self.log_weights.dtype

    def _map(self, fn: Callable[[Tensor], Tensor]) -> SWGMM:
        return SWGMM._from_parts(
            fn(self.log_weights),
            fn(self.mean_speed),
            fn(self.mean_heading),
            fn(self.std_speed),
            fn(self.std_heading),
            fn(self.rho),
            self.windings,
        )

    def __getitem__(self, index: int | slice | Tensor | tuple[int | slice | Tensor, ...]) -> SWGMM:
        """Index the batch dimensions (never the component axis)."""
        idx = index if isinstance(index, tuple) else (index,)
        if any(i is Ellipsis for i in idx):  # type: ignore[comparison-overlap]
            raise IndexError("SWGMM indexing does not support '...'; index the batch axes only")
        return self._map(lambda t: t[idx])

    def reshape(self, *batch_shape: int) -> SWGMM:
        """The same mixtures with a new batch shape."""
        return self._map(lambda t: t.reshape(*batch_shape, self.num_components))

    def expand(self, *batch_shape: int) -> SWGMM:
        """The same mixtures broadcast to a larger batch shape (views, no copies)."""
        return self._map(lambda t: t.expand(*batch_shape, self.num_components))

    def to(
        self, device: torch.device | str | None = None, dtype: torch.dtype | None = None
    ) -> SWGMM:
        """The mixtures on ``device`` in ``dtype`` (itself when they are there already, so a
        rollout step can call it at no cost)."""
        ref = self.log_weights
        same_device = device is None or ref.device == torch.device(device)
        if same_device and (dtype is None or ref.dtype == dtype):
            return self
        return self._map(lambda t: t.to(device=device, dtype=dtype))

    def detach(self) -> SWGMM:
        return self._map(lambda t: t.detach())

    def __repr__(self) -> str:
        return (
            f"SWGMM(batch_shape={tuple(self.batch_shape)}, K={self.num_components}, "
            f"windings={self.windings}, dtype={self.dtype}, device={self.device})"
        )

    # ------------------------------------------------------------------ density

    def log_prob(
        self, speed: TensorLike, heading: TensorLike, heading_std_rad: float | None = None
    ) -> Tensor:
        """Natural log density over (m/s, rad) at ``speed``/``heading`` broadcastable to ``(...)``.

        With ``heading_std_rad`` this is the paper's fixed-angular-variance variant: every
        component's heading standard deviation is replaced by ``heading_std_rad`` and its
        correlation set to 0, so the score rewards modes in the right direction regardless of
        how sharp the model claims them to be (the paper uses 20°).
        """
        s = _as_tensor(speed, like=self.log_weights)[..., None]  # (..., 1)
        a = _as_tensor(heading, like=self.log_weights)[..., None]
        try:
            np.broadcast_shapes(tuple(s.shape[:-1]), tuple(a.shape[:-1]), tuple(self.batch_shape))
        except ValueError:
            raise ValueError(
                f"speed {tuple(s.shape[:-1])} and heading {tuple(a.shape[:-1])} do not "
                f"broadcast with the mixtures' batch shape {tuple(self.batch_shape)}"
            ) from None
        std_heading, rho = self.std_heading, self.rho
        if heading_std_rad is not None:
            if not heading_std_rad > 0:
                raise ValueError(f"heading_std_rad must be > 0, got {heading_std_rad}")
            std_heading = torch.full_like(std_heading, float(heading_std_rad))
            rho = torch.zeros_like(rho)
        d_speed = s - self.mean_speed  # (..., K)
        d_heading0 = wrap_residual(a - self.mean_heading)  # (..., K) in [-π, π)
        shifts = TWO_PI * torch.tensor(self.windings, dtype=self.dtype, device=self.device)
        d_heading = d_heading0[..., None] + shifts  # (..., K, W)
        log_n = _log_normal_2d(
            d_speed[..., None],
            d_heading,
            self.std_speed[..., None],
            std_heading[..., None],
            rho[..., None],
        )
        joint = (self.log_weights[..., None] + log_n).flatten(-2)  # (..., K·W)
        return torch.logsumexp(joint, dim=-1)

    # ------------------------------------------------------------------ modes and samples

    def modes(self) -> Modes:
        """Component means and weights, sorted by weight (largest first) along K."""
        order = torch.argsort(self.log_weights, dim=-1, descending=True)
        return Modes(
            weights=torch.gather(self.weights, -1, order),
            speed_mps=torch.gather(self.mean_speed, -1, order),
            heading_rad=torch.gather(self.mean_heading, -1, order),
        )

    def sample(self, n: int, generator: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
        """``n`` draws per mixture: speeds and headings, each ``(n, ...)``.

        A component is drawn by weight, then (speed, heading) from its unwrapped normal; the
        heading is wrapped to [0, 2π). Speed follows the density's plain Gaussian and can be
        negative for slow, wide components.
        """
        flat_w = self.weights.reshape(-1, self.num_components)  # (B, K)
        comp = torch.multinomial(flat_w, n, replacement=True, generator=generator)  # (B, n)

        def pick(t: Tensor) -> Tensor:  # (..., K) -> (n, B)
            return t.reshape(-1, self.num_components).gather(1, comp).T

        noise = torch.randn(
            (2, n, comp.shape[0]), generator=generator, dtype=self.dtype, device=self.device
        )
        std_s, std_a, rho = pick(self.std_speed), pick(self.std_heading), pick(self.rho)
        speed = pick(self.mean_speed) + std_s * noise[0]
        heading = pick(self.mean_heading) + std_a * (
            rho * noise[0] + torch.sqrt((1 - rho) * (1 + rho)) * noise[1]
        )
        shape = (n, *self.batch_shape)
        return speed.reshape(shape), wrap_heading(heading).reshape(shape)

    # ------------------------------------------------------------------ posterior

    def product_with_gaussian(
        self,
        speed: TensorLike,
        heading: TensorLike,
        speed_var: TensorLike,
        heading_var: TensorLike,
        centre_windings: Sequence[int] = (0,),
    ) -> SWGMM:
        """The normalised product of this mixture with an axis-aligned Gaussian, in closed form.

        The Gaussian, centred at (``speed``, ``heading``) with variances ``speed_var`` and
        ``heading_var`` (all broadcastable to ``(...)``), is wrapped like the mixture. Each
        copy of its centre, m_kd = (speed, μ_θk + wrap(heading − μ_θk) + 2πd) for d in
        ``centre_windings``, turns component k into a Gaussian component

            Σ'_kd = Σ_k − Σ_k (Σ_k + S)⁻¹ Σ_k,   μ'_kd = μ_k + Σ_k (Σ_k + S)⁻¹ (m_kd − μ_k),
            w'_kd ∝ w_k N(m_kd; μ_k, Σ_k + S),   S = diag(speed_var, heading_var).

        The default keeps only the copy within π of each component mean, so K is kept and
        posterior mode k continues prior mode k; a left-out copy at residual r carries relative
        weight exp(−((2π − |r|)² − r²) / (2 (σ²_θk + heading_var))) within component k,
        negligible unless both the component and the transition are broad or the component lies
        opposite the centre (where its posterior weight is small anyway).
        ``centre_windings=(-1, 0, 1)`` gives the product up to the winding truncation, with K·3
        components ordered component-major.
        """
        like = self.log_weights
        shifts = TWO_PI * torch.tensor(tuple(centre_windings), dtype=self.dtype, device=self.device)
        m_s = _as_tensor(speed, like=like)[..., None, None]
        a0 = _as_tensor(heading, like=like)[..., None]
        v_s = _as_tensor(speed_var, like=like)[..., None, None]
        v_a = _as_tensor(heading_var, like=like)[..., None, None]

        def per_copy(t: Tensor) -> Tensor:  # (..., K) -> (..., K, 1)
            return t[..., None]

        mean_s, mean_a = per_copy(self.mean_speed), per_copy(self.mean_heading)
        d_s = m_s - mean_s  # (..., K, 1)
        d_a = wrap_residual(a0 - self.mean_heading)[..., None] + shifts  # (..., K, W)
        var_s, var_a = per_copy(self.std_speed) ** 2, per_copy(self.std_heading) ** 2
        c = per_copy(self.rho * self.std_speed * self.std_heading)
        # A = Σ + S and its closed-form 2x2 inverse.
        a11, a22, a12 = var_s + v_s, var_a + v_a, c
        det = a11 * a22 - a12 * a12
        i11, i22, i12 = a22 / det, a11 / det, -a12 / det
        # Gain G = Σ A⁻¹.
        g11 = var_s * i11 + c * i12
        g12 = var_s * i12 + c * i22
        g21 = c * i11 + var_a * i12
        g22 = c * i12 + var_a * i22
        new_speed = mean_s + g11 * d_s + g12 * d_a
        new_heading = mean_a + g21 * d_s + g22 * d_a
        # Σ' = Σ − G Σ.
        std_s = torch.sqrt(var_s - (g11 * var_s + g12 * c))
        std_a = torch.sqrt(var_a - (g21 * c + g22 * var_a))
        new_rho = (c - (g11 * c + g12 * var_a)) / (std_s * std_a)
        sqrt_a11, sqrt_a22 = torch.sqrt(a11), torch.sqrt(a22)
        log_evidence = _log_normal_2d(d_s, d_a, sqrt_a11, sqrt_a22, a12 / (sqrt_a11 * sqrt_a22))
        log_w = per_copy(self.log_weights) + log_evidence  # (..., K, W)
        shape = log_w.shape

        def flat(t: Tensor) -> Tensor:
            return t.expand(shape).flatten(-2)

        return SWGMM._from_parts(
            torch.log_softmax(flat(log_w), dim=-1),
            flat(new_speed),
            flat(new_heading),
            flat(std_s),
            flat(std_a),
            flat(new_rho),
            self.windings,
        )

    # ------------------------------------------------------------------ export

    def to_numpy(self) -> SWGMMArrays:
        """The parameters as float64 numpy arrays."""

        def np64(t: Tensor) -> np.ndarray:
            return np.asarray(t.detach().cpu().to(torch.float64).numpy())

        return SWGMMArrays(
            np64(self.weights), np64(self.mean_speed), np64(self.mean_heading), np64(self.cov)
        )

    def to_cliff_rows(
        self,
        xy: npt.ArrayLike,
        motion_ratio: npt.ArrayLike = 1.0,
        observation_ratio: npt.ArrayLike = 1.0,
        min_weight: float = 0.0,
    ) -> np.ndarray:
        """CLiFF-map CSV rows ``(R, 11)`` for mixtures with batch shape ``(M,)`` at ``xy (M, 2)``.

        Columns ``x, y, θ, ρ, c_θθ, c_θρ, c_ρθ, c_ρρ, w, motion_ratio, observation_ratio``
        (angle-first, as MATLAB CLiFF-map writes them); components with weight ≤ ``min_weight``
        are left out. The inverse of :meth:`from_cliff_rows`.
        """
        arr = self.to_numpy()
        locs = np.asarray(xy, dtype=float)
        if arr.weights.ndim != 2 or locs.shape != (arr.weights.shape[0], 2):
            raise ValueError(
                f"to_cliff_rows needs batch shape (M,) and xy (M, 2); got {arr.weights.shape[:-1]}"
                f" and {locs.shape}"
            )
        m, k = arr.weights.shape
        motion = np.broadcast_to(np.asarray(motion_ratio, dtype=float), (m,))
        observed = np.broadcast_to(np.asarray(observation_ratio, dtype=float), (m,))
        rows = np.column_stack(
            [
                np.repeat(locs, k, axis=0),
                arr.mean_heading_rad.reshape(-1),
                arr.mean_speed_mps.reshape(-1),
                arr.cov[..., 1, 1].reshape(-1),
                arr.cov[..., 1, 0].reshape(-1),
                arr.cov[..., 0, 1].reshape(-1),
                arr.cov[..., 0, 0].reshape(-1),
                arr.weights.reshape(-1),
                np.repeat(motion, k),
                np.repeat(observed, k),
            ]
        )
        return rows[rows[:, 8] > min_weight]


def cliff_component_problems(rows: npt.ArrayLike, min_det: float = 0.0) -> np.ndarray:
    """``(N,)`` str: why :meth:`SWGMM.from_cliff_rows` drops each row's component, ``""`` for
    one it keeps. Rows ``(N, ≥9)`` are in the MATLAB CLiFF-map layout (see there)."""
    table = np.asarray(rows, dtype=float)
    var_a, var_s, weight = table[:, 4], table[:, 7], table[:, 8]
    cov_ar = 0.5 * (table[:, 5] + table[:, 6])
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        det = var_a * var_s - cov_ar**2
        rho = cov_ar / (np.sqrt(var_s) * np.sqrt(var_a))  # as SWGMM stores it
        finite = np.isfinite(table[:, 2:9]).all(axis=1) & np.isfinite(det)
        return np.select(
            [~finite, weight <= 0, (var_a <= 0) | (var_s <= 0), (det <= min_det) | ~(abs(rho) < 1)],
            [
                "a NaN or infinite value",
                "a weight <= 0",
                "a variance <= 0",
                f"a determinant <= {min_det:g} (not positive-definite, or too small for float64)",
            ],
            default="",
        )


def check_query_shapes(xy: TensorLike, speed: TensorLike, heading: TensorLike) -> int:
    """M, for a field query of positions ``xy (M, 2)`` with ``speed`` and ``heading`` each
    ``(M,)`` or a scalar; raises ValueError naming the shapes otherwise (a bare broadcast would
    silently score one position's mixture against many velocities)."""
    shapes = {"xy": _shape(xy), "speed": _shape(speed), "heading": _shape(heading)}
    xy_shape = shapes["xy"]
    m = int(xy_shape[0]) if len(xy_shape) == 2 and xy_shape[1] == 2 else None
    if m is None or any(shapes[k] not in ((), (m,)) for k in ("speed", "heading")):
        raise ValueError(
            "log_prob needs positions xy (M, 2) and speed, heading (M,) (or scalars); got "
            + ", ".join(f"{k} {v}" for k, v in shapes.items())
        )
    return m


def _shape(value: TensorLike) -> tuple[int, ...]:
    return tuple(value.shape) if isinstance(value, Tensor) else tuple(np.shape(np.asarray(value)))


def _check_cov(cov: Tensor, weights_shape: torch.Size) -> None:
    if cov.shape != (*weights_shape, 2, 2):
        raise ValueError(
            f"cov must have shape {(*weights_shape, 2, 2)} (weights' shape + (2, 2)), "
            f"got {tuple(cov.shape)}"
        )
    if cov.numel() == 0:
        return
    if not torch.allclose(cov[..., 0, 1], cov[..., 1, 0]):
        raise ValueError("cov must be symmetric")
    var_s, var_a, c = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
    if not bool(((var_s > 0) & (var_a > 0) & (c * c < var_s * var_a)).all()):
        raise ValueError("cov must be positive-definite (positive variances, |correlation| < 1)")
