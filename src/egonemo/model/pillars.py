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
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from egonemo.model.bev import BEVGrid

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
        wants it; call ``.contiguous()`` for the default layout.
        """
        flat = FlatPoints(clouds, self.grid, self.z_range_m)
        feats = decorate(flat, self.grid)  # (N, 9)
        with torch.autocast(feats.device.type, enabled=False):
            y = self.normalized(feats.float())  # (N, C) = BN(linear(f)); BN sees real points only
            canvas = F.relu(pillar_max(y, flat.pillar, flat.num_pillars))  # (B·H·W, C)
        n = self.grid.num_cells
        return canvas.view(flat.batch_size, n, n, self.channels).permute(0, 3, 1, 2)

    def normalized(self, feats: Tensor) -> Tensor:
        """``BatchNorm1d(Linear(feats))`` for ``feats (N, 9)``, as one ``addmm`` (module doc).

        In training mode with at least two points the batch statistics are used and the running
        ones updated; otherwise the running ones (batch statistics of fewer than two values are
        undefined, so such a batch is normalised with the running ones and does not update them).
        The one computation of the point features: the ONNX export calls it too.
        """
        w, bn = self.linear.weight, self.norm  # (C, 9)
        n = feats.shape[0]
        if bn.training and n >= 2:
            mean_f = feats.mean(dim=0)  # (9,)
            centred = feats - mean_f
            cov = centred.T @ centred / n  # (9, 9), biased as BatchNorm normalises
            mean = w @ mean_f  # (C,)
            var = ((w @ cov) * w).sum(dim=1)  # (C,) = diag(W Σ Wᵀ)
            if bn.track_running_stats:
                assert bn.running_mean is not None and bn.running_var is not None
                assert bn.num_batches_tracked is not None
                with torch.no_grad():
                    bn.num_batches_tracked.add_(1)
                    m = (
                        bn.momentum
                        if bn.momentum is not None
                        else 1 / float(bn.num_batches_tracked)
                    )
                    bn.running_mean.lerp_(mean.detach(), m)
                    bn.running_var.lerp_(var.detach() * (n / (n - 1)), m)
        else:
            assert bn.running_mean is not None and bn.running_var is not None
            mean, var = bn.running_mean, bn.running_var
        weight, bias = self.folded_linear(mean, var)
        return torch.addmm(bias, feats, weight.T)

    def folded_linear(self, mean: Tensor, var: Tensor) -> tuple[Tensor, Tensor]:
        """The linear layer with a BatchNorm of statistics ``mean, var (C,)`` folded in: weight
        ``(C, 9)`` and bias ``(C,)``."""
        bn = self.norm
        scale = bn.weight / torch.sqrt(var + bn.eps)  # (C,)
        return self.linear.weight * scale[:, None], bn.bias - scale * mean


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
