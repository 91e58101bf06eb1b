"""A trained EgoNeMo in its inference form: BatchNorm folded into the convolutions and the pillar
encoder as one compiled pass over the points. The same function as the eager model, at a
fraction of the CPU time: BEV features and frequency maps within 1e-5 (tested; 3e-6 on the
packaged models), mixture parameters within 6e-6 except the mean headings, an ``atan2`` of the
head's 2-vectors that amplifies rounding where a vector is short (5e-5 rad).

    fast = optimize_for_inference(model)        # a new module; ``model`` is untouched
    bev = fast.encode(clouds)                    # as model.encode(clouds)

What it changes, and why each (measured per stage in ``benchmarks/RESULTS.md``, "Inference on
the CPU"):

- **BatchNorm folded** into the conv (or transposed conv) before it
  (:func:`torch.nn.utils.fusion.fuse_conv_bn_eval`; the BatchNorm becomes an ``Identity``):
  one op fewer per layer and one pass less over each feature map. It brings the paper's
  network from 1.22× to 1.15× its FLOP floor on two threads (1.16× to 1.09× on one).
- **The pillar encoder in one pass** (:func:`pillar_canvas`, numba): the eager path builds the
  9 decorated features with a dozen torch ops over all points (masks, ``index_add``, gathers,
  ``cat``), then a matmul and a ``scatter_reduce`` into the canvas; here one loop counts the
  pillars, a second decorates each point, applies the folded linear layer and keeps the
  per-pillar max, straight into the channels-last canvas. A 34k-point scan: ~6.5 ms → ~1.2 ms on
  one core. Written by hand because no library does PointPillars' dense scatter on a CPU
  without compiled extensions (spconv, mmcv, torch_scatter), and numba is already used here.

Tried and not kept (measured on this CPU, torch 2.13): ``torch.compile`` (inductor with
freezing) was slower than the folded eager model and 4e-2 off in the outputs; TorchScript's
``freeze`` + ``optimize_for_inference`` cannot script the backbone's ``interpolate``; oneDNN's
fused conv + ReLU (``torch.ops.mkldnn._convolution_pointwise``) was no faster at these sizes;
the pillar pass on two threads was slower than on one (torch's OpenMP workers spin after each
op and compete with it); keeping freed memory in glibc's heap (``mallopt``) was within the
noise of glibc's own adaptive threshold (a fixed 128 kB threshold is ~40 % slower).

The inference form is for evaluation mode only: it has no BatchNorm left to train and its
pillar pass has no gradient. :class:`~egonemo.model.estimator.MoDEstimator` uses it by
default (``optimize=True``).
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Sequence

import numba
import numpy as np
import torch
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from egonemo.model.bev import BEVGrid
from egonemo.model.network import EgoNeMo
from egonemo.model.pillars import PillarEncoder, check_cloud

_CONVS = (nn.Conv2d, nn.ConvTranspose2d)


def fold_batchnorm(module: nn.Module) -> int:
    """Fold, in place, every BatchNorm2d that directly follows a Conv2d or ConvTranspose2d in
    an ``nn.Sequential`` of ``module`` (in eval mode) into that conv; returns how many.

    The folded BatchNorm becomes an ``nn.Identity``, so the layer indices (and the parts of
    the state dict that remain) keep their names.
    """
    if module.training:
        raise ValueError("fold_batchnorm needs a module in eval mode (it uses running stats)")
    folded = 0
    for seq in module.modules():
        if not isinstance(seq, nn.Sequential):
            continue
        names = list(seq._modules)
        for first, second in itertools.pairwise(names):
            conv, norm = seq._modules[first], seq._modules[second]
            if isinstance(conv, _CONVS) and isinstance(norm, nn.BatchNorm2d):
                transpose = isinstance(conv, nn.ConvTranspose2d)
                fused = fuse_conv_bn_eval(conv, norm, transpose=transpose)
                seq._modules[first] = fused.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
                seq._modules[second] = nn.Identity()
                folded += 1
    return folded


class CompiledPillarEncoder(nn.Module):
    """:class:`~egonemo.model.pillars.PillarEncoder` in evaluation mode as one compiled pass
    (:func:`pillar_canvas`) on the CPU; on other devices, the eager encoder's own forward."""

    def __init__(self, encoder: PillarEncoder) -> None:
        super().__init__()
        if encoder.training:
            raise ValueError("CompiledPillarEncoder needs the encoder in eval mode")
        self.eager = encoder
        self.grid: BEVGrid = encoder.grid
        self.channels = encoder.channels
        self.z_range_m = encoder.z_range_m
        bn = encoder.norm
        assert bn.running_mean is not None and bn.running_var is not None
        with torch.no_grad():
            weight, bias = encoder.folded_linear(bn.running_mean, bn.running_var)
        self.register_buffer("weight_t", weight.T.contiguous().float())  # (9, C)
        self.register_buffer("bias", bias.float())

    def forward(self, clouds: Sequence[Tensor]) -> Tensor:
        """B clouds ``(N_b, 3|4)`` in the base frame → ``(B, C, H, W)``, channels-last."""
        if len(clouds) == 0:
            raise ValueError("need at least one point cloud")
        weight_t: Tensor = self.weight_t  # type: ignore[assignment]
        if weight_t.device.type != "cpu" or torch.is_grad_enabled():
            return self.eager(clouds)  # type: ignore[no-any-return]
        n = self.grid.num_cells
        canvas = torch.zeros(len(clouds), n, n, self.channels)  # (B, H, W, C)
        w, b = weight_t.numpy(), self.bias.numpy()  # type: ignore[operator]
        for i, cloud in enumerate(clouds):
            check_cloud(i, cloud)
            points = cloud.detach().to("cpu", torch.float32).contiguous().numpy()
            out = canvas[i].view(n * n, self.channels).numpy()
            pillar_canvas(points, self.grid, self.z_range_m, w, b, out)
        return canvas.permute(0, 3, 1, 2)


def pillar_canvas(
    points: np.ndarray,
    grid: BEVGrid,
    z_range_m: tuple[float, float],
    weight_t: np.ndarray,
    bias: np.ndarray,
    canvas: np.ndarray,
) -> None:
    """The pillar encoder of one cloud into ``canvas (n·n, C)`` (zeros on entry), compiled.

    ``points (N, 3|4)`` float32 (x, y, z[, intensity]) in the base frame; ``weight_t (9, C)``
    and ``bias (C,)`` the linear layer with its BatchNorm folded in. Each kept point (inside
    the crop and the z range, finite) is decorated with PointPillars' 9 features, mapped to C
    and max-reduced into its pillar; as the canvas starts at 0, the max is also the ReLU (and
    an empty pillar reads 0), as in the eager encoder. The same float32 arithmetic as
    :class:`~egonemo.model.pillars.FlatPoints` and :func:`~egonemo.model.pillars.decorate`
    (cell indices, sums in point order, the mean as total / count), so a pillar gets exactly
    the eager path's points and features; only the order of the 9 products differs from MKL's.
    One thread: a second one, sharing the pillars, was slower (torch's OpenMP workers spin
    after each op and compete with it).
    """
    n = grid.num_cells
    half, cell = np.float32(grid.half_extent_m), np.float32(grid.cell_m)
    pillar, mean = _pillar_means(
        points, n, half, cell, np.float32(z_range_m[0]), np.float32(z_range_m[1])
    )
    _pillar_max(points, pillar, mean, n, half, cell, weight_t, bias, canvas)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pillar_means(
    points: np.ndarray,
    n: int,
    half_m: np.float32,
    cell_m: np.float32,
    z_lo: np.float32,
    z_hi: np.float32,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover (compiled; tested via pillar_canvas)
    """Each point's flat pillar ``(N,)`` (−1: dropped) and each pillar's point mean ``(n·n, 3)``."""
    num, dims = points.shape
    pillar = np.full(num, -1, np.int64)
    count = np.zeros(n * n, np.float32)
    mean = np.zeros((n * n, 3), np.float32)  # sums, then means
    for i in range(num):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        finite = np.isfinite(x) and np.isfinite(y) and np.isfinite(z)
        if dims == 4:
            finite = finite and np.isfinite(points[i, 3])
        if not finite or not (z >= z_lo and z < z_hi):
            continue
        ix = np.floor((x + half_m) / cell_m)
        iy = np.floor((y + half_m) / cell_m)
        if ix < 0 or ix >= n or iy < 0 or iy >= n:
            continue
        p = int(iy) * n + int(ix)
        pillar[i] = p
        count[p] += np.float32(1.0)
        mean[p, 0] += x
        mean[p, 1] += y
        mean[p, 2] += z
    for p in range(n * n):
        if count[p] > 0:
            for d in range(3):
                mean[p, d] /= count[p]
    return pillar, mean


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pillar_max(
    points: np.ndarray,
    pillar: np.ndarray,
    mean: np.ndarray,
    n: int,
    half_m: np.float32,
    cell_m: np.float32,
    weight_t: np.ndarray,
    bias: np.ndarray,
    canvas: np.ndarray,
) -> None:  # pragma: no cover (compiled; tested via pillar_canvas)
    """Decorate, map and max-reduce every kept point into its pillar's canvas row."""
    num, dims = points.shape
    channels = canvas.shape[1]
    half = np.float32(0.5)
    for i in range(num):
        p = pillar[i]
        if p < 0:
            continue
        iy = p // n
        ix = p - iy * n
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        intensity = points[i, 3] if dims == 4 else np.float32(0.0)
        dx, dy, dz = x - mean[p, 0], y - mean[p, 1], z - mean[p, 2]
        cx = x - (-half_m + (np.float32(ix) + half) * cell_m)
        cy = y - (-half_m + (np.float32(iy) + half) * cell_m)
        # Channels innermost: the loop vectorises (8 channels per AVX2 op) without fastmath;
        # the sum is a tree, not a chain, so that its latency does not bound the loop.
        for j in range(channels):
            a = bias[j] + x * weight_t[0, j]
            b = y * weight_t[1, j] + z * weight_t[2, j]
            c = intensity * weight_t[3, j] + dx * weight_t[4, j]
            d = dy * weight_t[5, j] + dz * weight_t[6, j]
            e = cx * weight_t[7, j] + cy * weight_t[8, j]
            v = ((a + b) + (c + d)) + e
            old = canvas[p, j]
            canvas[p, j] = v if v > old else old


def optimize_for_inference(model: EgoNeMo) -> EgoNeMo:
    """A copy of ``model`` in eval mode with BatchNorm folded (:func:`fold_batchnorm`) and the
    pillar encoder compiled (:class:`CompiledPillarEncoder`); ``model`` itself is unchanged.

    The copy computes the same function (within float32 rounding) and answers ``encode``,
    ``motion`` and ``frequency`` as the original; it is not for training.
    """
    fast = copy.deepcopy(model).eval()
    for part in (fast.occupancy_encoder, fast.backbone, fast.frequency_head):
        if part is not None:
            fold_batchnorm(part)
    if fast.pillars is not None:
        fast.pillars = CompiledPillarEncoder(fast.pillars)  # type: ignore[assignment]
    return fast
