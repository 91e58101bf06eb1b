"""Dense dynamic PointPillars: points → decorated points → PFN → (B, C, H, W) pseudo-image.

Every BEV cell is a pillar. With only B·H·W cells there is no need for the hard-voxel layout
(P pillars × 32 point slots, caps that drop points depending on their order, padding slots
that leak into BatchNorm): each point carries its flat cell index and the pillar statistics
are scatter ops. Per point (PointPillars' 9 features, built as new tensors, never views):

    x, y, z, intensity, x − x̄, y − ȳ, z − z̄ (offsets to the pillar's point mean),
    x − x_c, y − y_c (offsets to the pillar centre)

then Linear (no bias) → BatchNorm over the real points of the batch → ReLU, and a max over
the points of each pillar (``scatter_reduce("amax")``, exact in any order). Empty pillars
read 0, which is also the smallest value a ReLU feature can take. Written by hand because the
libraries that do this (spconv, mmcv, torch_scatter) need compiled extensions.

How it is computed (the same function, a quarter of the time of the plain layer sequence on a
CPU, where these per-point ops were most of a lean training step; ``benchmarks/RESULTS.md``):

- BatchNorm is folded into the linear layer. Its batch statistics are those of ``W f`` over
  the points, i.e. ``W μ_f`` and ``diag(W Σ_f Wᵀ)`` from the 9 × 9 moments of the features, so
  no (N, C) tensor is normalised; one ``addmm`` gives the normalised features. The running
  statistics are updated as ``BatchNorm1d`` does (unbiased variance, the same momentum).
- ReLU is monotone, so the max over a pillar of ReLU(y) is ReLU of the max of y: it runs on
  the (B·H·W, C) canvas instead of the (N, C) points.
- The max's backward (:class:`PillarMax`) sends each pillar's gradient to the point that holds
  the max: one gather and one compare, instead of torch's general ``amax`` backward, which
  also counts and splits ties. Points that tie exactly (duplicates) each get the full
  gradient; the forward values are unchanged.
- The pillar encoder runs in float32 whatever the autocast (the statistics need it), and its
  output keeps the canvas' channels-last layout (no copy to NCHW and back).
- On the CPU (:meth:`PillarEncoder.forward_compiled`) none of the per-point tensors is built:
  the linear layer splits exactly into a part on each point's (dx, dy, z, intensity) and a part
  constant over its pillar (:func:`split_pillar_weights`), compiled loops
  (:mod:`egonemo.model.pillar_kernels`) find the cells, sum the moments from which the 9
  features' mean and covariance follow (:func:`feature_moments`) and keep each pillar's max of
  the point part, with its own backward (:class:`PointMax`); the pillar part, BatchNorm's
  statistics and the fold stay torch ops, so autograd sees the same function of the
  parameters. Tested equal to the torch ops (values, gradients, running statistics). Where
  points tie exactly it sends the gradient through one of them (the torch ops: each).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from egonemo.model.bev import BEVGrid
from egonemo.model.pillar_kernels import (
    pillar_cells,
    pillar_sums,
    point_max,
    point_max_grad,
)

#: Features per decorated point.
NUM_POINT_FEATURES = 9


def check_cloud(index: int, cloud: Tensor) -> None:
    """Raise ValueError unless cloud ``index`` of a batch is ``(N, 3)`` or ``(N, 4)``."""
    if cloud.ndim != 2 or cloud.shape[1] not in (3, 4):
        raise ValueError(f"cloud {index} must be (N, 3) or (N, 4), got {tuple(cloud.shape)}")


class FlatPoints:
    """The clouds of a batch, concatenated and cropped, with each point's flat pillar index."""

    def __init__(
        self,
        clouds: Sequence[Tensor],
        grid: BEVGrid,
        z_range_m: tuple[float, float],
    ) -> None:
        """``clouds``: B tensors ``(N_b, 3|4)`` (x, y, z[, intensity]) in the base frame.

        Points outside the crop or the z range are dropped; a missing intensity is 0.
        """
        if len(clouds) == 0:
            raise ValueError("need at least one point cloud")
        device = clouds[0].device
        parts, batch_ids = [], []
        for b, cloud in enumerate(clouds):
            check_cloud(b, cloud)
            cloud = cloud.to(device=device, dtype=torch.float32)
            if cloud.shape[1] == 3:
                cloud = torch.cat([cloud, cloud.new_zeros(len(cloud), 1)], dim=1)
            parts.append(cloud)
            batch_ids.append(torch.full((len(cloud),), b, dtype=torch.long, device=device))
        points = torch.cat(parts)  # (N, 4)
        batch = torch.cat(batch_ids)  # (N,)
        ix, iy, inside = grid.cell_index(points[:, :2])
        z = points[:, 2]
        keep = inside & (z >= z_range_m[0]) & (z < z_range_m[1]) & points.isfinite().all(1)
        n = grid.num_cells
        self.batch_size = len(clouds)
        """B, given explicitly (never inferred from the last point's batch index)."""
        self.num_pillars = self.batch_size * n * n
        """B·H·W: the length of the flat pillar axis."""
        self.points = points[keep]
        """(N, 4) the kept points."""
        self.batch = batch[keep]
        """(N,) which cloud each kept point came from."""
        self.ix, self.iy = ix[keep], iy[keep]
        """(N,) column and row of each kept point's pillar."""
        self.pillar = (self.batch * n + self.iy) * n + self.ix
        """(N,) flat pillar index ``(b·H + iy)·W + ix``."""


def decorate(flat: FlatPoints, grid: BEVGrid) -> Tensor:
    """The 9 PointPillars features of every kept point, ``(N, 9)``."""
    xyz = flat.points[:, :3]  # (N, 3)
    count = torch.zeros(flat.num_pillars, dtype=xyz.dtype, device=xyz.device)
    count.index_add_(0, flat.pillar, torch.ones_like(xyz[:, 0]))  # (B·H·W,)
    total = xyz.new_zeros(flat.num_pillars, 3).index_add_(0, flat.pillar, xyz)
    mean = total / count.clamp_min(1.0)[:, None]  # (B·H·W, 3)
    centres = -grid.half_extent_m + (torch.stack([flat.ix, flat.iy], 1) + 0.5) * grid.cell_m
    return torch.cat(
        [
            flat.points,  # x, y, z, intensity
            xyz - mean[flat.pillar],  # offsets to the pillar mean
            xyz[:, :2] - centres.to(xyz.dtype),  # offsets to the pillar centre
        ],
        dim=1,
    )


class PillarEncoder(nn.Module):
    """Point clouds → pseudo-image ``(B, C, H, W)`` (one PFN layer, as PointPillars)."""

    def __init__(
        self,
        grid: BEVGrid,
        channels: int = 64,
        z_range_m: tuple[float, float] = (-3.0, 5.0),
        bn_momentum: float = 0.01,
        bn_eps: float = 1e-3,
    ) -> None:
        super().__init__()
        self.grid = grid
        self.channels = channels
        self.z_range_m = z_range_m
        self.linear = nn.Linear(NUM_POINT_FEATURES, channels, bias=False)
        # Holds the BatchNorm's parameters and running statistics; applied by normalized().
        self.norm = nn.BatchNorm1d(channels, eps=bn_eps, momentum=bn_momentum)

    def forward(self, clouds: Sequence[Tensor]) -> Tensor:
        """``clouds``: B tensors ``(N_b, 3|4)`` in the base frame → ``(B, C, H, W)``.

        The result is channels-last in memory (``(B, H, W, C)`` strides), as the backbone
        wants it; call ``.contiguous()`` for the default layout. On the CPU the per-point work
        runs compiled (:meth:`forward_compiled`), elsewhere as torch ops
        (:meth:`forward_torch`); the two compute the same function and the same gradients of
        the parameters. Clouds that require a gradient of their own take the torch ops, whose
        features are differentiable in the points.
        """
        on_cpu = len(clouds) > 0 and all(c.device.type == "cpu" for c in clouds)
        points_grad = torch.is_grad_enabled() and any(c.requires_grad for c in clouds)
        if on_cpu and not points_grad:
            return self.forward_compiled(clouds)
        return self.forward_torch(clouds)

    def forward_torch(self, clouds: Sequence[Tensor]) -> Tensor:
        """:meth:`forward` as torch ops on any device: the ``(N, 9)`` decorated features, one
        ``addmm`` and a scatter max."""
        flat = FlatPoints(clouds, self.grid, self.z_range_m)
        feats = decorate(flat, self.grid)  # (N, 9)
        with torch.autocast(feats.device.type, enabled=False):
            y = self.normalized(feats.float())  # (N, C) = BN(linear(f)); BN sees real points only
            canvas = F.relu(pillar_max(y, flat.pillar, flat.num_pillars))  # (B·H·W, C)
        n = self.grid.num_cells
        return canvas.view(flat.batch_size, n, n, self.channels).permute(0, 3, 1, 2)

    def forward_compiled(self, clouds: Sequence[Tensor]) -> Tensor:
        """:meth:`forward` on the CPU with the per-point loops compiled
        (:mod:`egonemo.model.pillar_kernels`): the linear layer split into a point part and a
        pillar part (:func:`split_pillar_weights`), BatchNorm's batch statistics from the
        features' moments (:func:`feature_moments`), the max of the point part per pillar with
        its own backward (:class:`PointMax`). No ``(N, 9)`` or ``(N, C)`` tensor is built."""
        if len(clouds) == 0:
            raise ValueError("need at least one point cloud")
        grid, n = self.grid, self.grid.num_cells
        parts = []
        for b, cloud in enumerate(clouds):
            check_cloud(b, cloud)
            part = cloud.detach().to(torch.float32)
            if part.shape[1] == 3:
                part = torch.cat([part, part.new_zeros(len(part), 1)], dim=1)
            parts.append(part)
        points = torch.cat(parts).contiguous().numpy()  # (N, 4)
        starts = np.cumsum([0] + [len(c) for c in clouds])
        half, cell = np.float32(grid.half_extent_m), np.float32(grid.cell_m)
        pillar = np.empty(len(points), np.int32)
        local = np.empty((len(points), 4), np.float32)
        lo, hi = np.float32(self.z_range_m[0]), np.float32(self.z_range_m[1])
        pillar_cells(points, starts, n, half, cell, lo, hi, pillar, local)
        num_pillars = len(clouds) * n * n
        count, total, local_sum, gram = pillar_sums(points, pillar, local, num_pillars)
        ids = np.flatnonzero(count)  # the K non-empty pillars
        # Each point's row among them; a dropped point's pillar, −1, reads the last entry, −1.
        slot_of_pillar = np.full(num_pillars + 1, -1, np.int32)
        slot_of_pillar[ids] = np.arange(len(ids), dtype=np.int32)
        slot = slot_of_pillar[pillar]
        # Each non-empty pillar's centre and mean: the inputs of the pillar part.
        centres = grid.cell_centres().numpy()
        centre = np.stack([centres[ids % n], centres[(ids // n) % n]], 1)  # (K, 2)
        mean = total[ids] / count[ids, None]  # (K, 3) float32, as decorate's means
        pillar_in = np.concatenate([centre, mean[:, :2] - centre, mean[:, 2:]], axis=1)

        bn = self.norm
        kept = int(count.sum())
        with torch.autocast("cpu", enabled=False):
            if bn.training and kept >= 2:
                mean_f, cov_f = feature_moments(
                    count[ids], centre, mean, local_sum[ids], local_sum.sum(0), gram
                )
                stats = self.batch_statistics(
                    torch.from_numpy(mean_f).float(), torch.from_numpy(cov_f).float(), kept
                )
            else:
                assert bn.running_mean is not None and bn.running_var is not None
                stats = bn.running_mean, bn.running_var
            weight, bias = self.folded_linear(*stats)  # (C, 9), (C,)
            point_weight, pillar_weight = split_pillar_weights(weight.T)  # (4, C), (5, C)
            values: Tensor = PointMax.apply(point_weight, local, slot, len(ids))  # type: ignore[no-untyped-call]
            rows = F.relu(values + torch.addmm(bias, torch.from_numpy(pillar_in), pillar_weight))
            canvas = rows.new_zeros(num_pillars, self.channels)
            canvas = canvas.index_copy(0, torch.from_numpy(ids), rows)  # (B·H·W, C)
        return canvas.view(len(clouds), n, n, self.channels).permute(0, 3, 1, 2)

    def normalized(self, feats: Tensor) -> Tensor:
        """``BatchNorm1d(Linear(feats))`` for ``feats (N, 9)``, as one ``addmm`` (module doc).

        In training mode with at least two points the batch statistics are used and the running
        ones updated; otherwise the running ones (batch statistics of fewer than two values are
        undefined, so such a batch is normalised with the running ones and does not update them).
        The one computation of the point features: the ONNX export calls it too.
        """
        bn = self.norm
        n = feats.shape[0]
        if bn.training and n >= 2:
            mean_f = feats.mean(dim=0)  # (9,)
            centred = feats - mean_f
            cov = centred.T @ centred / n  # (9, 9), biased as BatchNorm normalises
            mean, var = self.batch_statistics(mean_f, cov, n)
        else:
            assert bn.running_mean is not None and bn.running_var is not None
            mean, var = bn.running_mean, bn.running_var
        weight, bias = self.folded_linear(mean, var)
        return torch.addmm(bias, feats, weight.T)

    def batch_statistics(self, mean_f: Tensor, cov_f: Tensor, n: int) -> tuple[Tensor, Tensor]:
        """BatchNorm's batch mean and (biased) variance of ``Linear(f)`` over ``n ≥ 2`` points
        whose features have mean ``mean_f (9,)`` and covariance ``cov_f (9, 9)``: ``W μ_f`` and
        ``diag(W Σ_f Wᵀ)``, differentiable in W. Updates the running statistics as
        ``BatchNorm1d`` does (unbiased variance, the same momentum)."""
        w, bn = self.linear.weight, self.norm  # (C, 9)
        mean = w @ mean_f  # (C,)
        var = ((w @ cov_f) * w).sum(dim=1)  # (C,) = diag(W Σ Wᵀ)
        if bn.track_running_stats:
            assert bn.running_mean is not None and bn.running_var is not None
            assert bn.num_batches_tracked is not None
            with torch.no_grad():
                bn.num_batches_tracked.add_(1)
                m = bn.momentum if bn.momentum is not None else 1 / float(bn.num_batches_tracked)
                bn.running_mean.lerp_(mean.detach(), m)
                bn.running_var.lerp_(var.detach() * (n / (n - 1)), m)
        return mean, var

    def folded_linear(self, mean: Tensor, var: Tensor) -> tuple[Tensor, Tensor]:
        """The linear layer with a BatchNorm of statistics ``mean, var (C,)`` folded in: weight
        ``(C, 9)`` and bias ``(C,)``."""
        bn = self.norm
        scale = bn.weight / torch.sqrt(var + bn.eps)  # (C,)
        return self.linear.weight * scale[:, None], bn.bias - scale * mean


def split_pillar_weights(weight_t: Tensor) -> tuple[Tensor, Tensor]:
    """The linear layer on PointPillars' 9 features, ``weight_t (9, C)``, as the sum of a part
    that varies within a pillar and one that is constant over it: ``(4, C)`` on a point's
    (dx, dy, z, intensity), dx, dy its offset to the pillar centre, and ``(5, C)`` on the
    pillar's (cx, cy, mx − cx, my − cy, mz), its centre and point mean.

    With the features f = (x, y, z, i, x − mx, y − my, z − mz, x − cx, y − cy) and x = cx + dx:
    w·f = (w₀ + w₄ + w₇) dx + (w₁ + w₅ + w₈) dy + (w₂ + w₆) z + w₃ i
    + w₀ cx + w₁ cy − w₄ (mx − cx) − w₅ (my − cy) − w₆ mz.
    The max over a pillar's points of the first part plus the second is the max of w·f, so
    each point costs 4 products per channel instead of 9 and the mean is needed only once the
    pillar is complete. Differentiable (the training path uses it on the folded weight).
    """
    w = weight_t
    point = torch.stack([w[0] + w[4] + w[7], w[1] + w[5] + w[8], w[2] + w[6], w[3]])
    pillar = torch.stack([w[0], w[1], -w[4], -w[5], -w[6]])
    return point, pillar


#: The 9 features as f = G g + H q for a point's g = (dx, dy, z, i) and its pillar's
#: q = (cx, cy, mx, my, mz): x = cx + dx, x − mx = cx + dx − mx, x − cx = dx, and so on.
_G = np.array(
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0],
     [0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0]],
    dtype=np.float64,
)  # fmt: skip
_H = np.array(
    [[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [1, 0, -1, 0, 0],
     [0, 1, 0, -1, 0], [0, 0, 0, 0, -1], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]],
    dtype=np.float64,
)  # fmt: skip


def feature_moments(
    count: np.ndarray,
    centre: np.ndarray,
    mean: np.ndarray,
    local_sum: np.ndarray,
    local_total: np.ndarray,
    gram: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(9,)`` and biased covariance ``(9, 9)`` (float64) of the 9 decorated features
    over all kept points, without building them: from each non-empty pillar's point count
    ``(K,)``, centre ``(K, 2)``, mean ``(K, 3)`` and sums of its points' local coordinates
    ``(K, 4)``, the sum of all local coordinates ``(4,)`` and their Gram matrix ``(4, 4)``
    (:func:`~egonemo.model.pillar_kernels.pillar_sums`).

    With f = G g + H q (:data:`_G`, :data:`_H`): Σ f = G Σ g + H Σ n_p q_p and
    Σ f fᵀ = G (Σ g gᵀ) Gᵀ + G M Hᵀ + H Mᵀ Gᵀ + H (Σ n_p q_p q_pᵀ) Hᵀ, M = Σ_p (Σ_{i∈p} g_i) q_pᵀ.
    """
    q = np.concatenate([centre, mean], axis=1).astype(np.float64)  # (K, 5)
    n_p = count.astype(np.float64)
    total = float(n_p.sum())
    first = _G @ local_total + _H @ (n_p @ q)
    cross = local_sum.T @ q  # (4, 5)
    second = _G @ gram @ _G.T + _G @ cross @ _H.T + _H @ cross.T @ _G.T
    second += _H @ (q.T @ (n_p[:, None] * q)) @ _H.T
    mean_f = first / total
    return mean_f, second / total - np.outer(mean_f, mean_f)


class PointMax(torch.autograd.Function):
    """Per non-empty pillar, the max over its points of ``local @ weight`` (the point part of
    the linear layer), differentiable in ``weight (4, C)``; compiled
    (:func:`~egonemo.model.pillar_kernels.point_max`)."""

    @staticmethod
    def forward(
        ctx: Any, weight: Tensor, local: np.ndarray, slot: np.ndarray, num_slots: int
    ) -> Tensor:
        """``local (N, 4)`` float32, ``slot (N,)`` int32 each point's pillar row (−1: none)
        → ``(K, C)``."""
        w = weight.detach().contiguous().numpy()
        values, arg = point_max(local, slot, w, num_slots)
        ctx.arrays = local, arg
        return torch.from_numpy(values)

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor, None, None, None]:
        local, arg = ctx.arrays
        g = grad.detach().to(torch.float32).contiguous().numpy()
        return torch.from_numpy(point_max_grad(local, arg, g)).float(), None, None, None


class PillarMax(torch.autograd.Function):
    """Per-pillar, per-channel max of point features; the gradient goes to the max's point."""

    @staticmethod
    def forward(ctx: Any, values: Tensor, pillar: Tensor, num_pillars: int) -> Tensor:
        """``values (N, C)``, ``pillar (N,)`` the pillar of each row → ``(num_pillars, C)``, 0
        where a pillar has no point."""
        canvas = values.new_zeros(num_pillars, values.shape[1])
        index = pillar[:, None].expand(-1, values.shape[1])
        canvas.scatter_reduce_(0, index, values, "amax", include_self=False)
        ctx.save_for_backward(values, pillar, canvas)
        return canvas

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor, None, None]:
        values, pillar, canvas = ctx.saved_tensors
        # Whole rows (index_select) rather than an element-wise gather: several times faster.
        rows = grad.contiguous().index_select(0, pillar)  # (N, C) each point's pillar gradient
        lost = values != canvas.index_select(0, pillar)  # the point does not hold the max
        return rows.masked_fill_(lost, 0.0), None, None


def pillar_max(values: Tensor, pillar: Tensor, num_pillars: int) -> Tensor:
    """``values (N, C)`` reduced by max over the points of each of ``num_pillars`` pillars."""
    out: Tensor = PillarMax.apply(values, pillar, num_pillars)  # type: ignore[no-untyped-call]
    return out
