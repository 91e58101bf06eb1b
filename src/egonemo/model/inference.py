"""A trained EgoNeMo in its inference form: BatchNorm folded into the convolutions, the small
convolutions that are matrix products run as such, and the pillar encoder as compiled passes over
the points. The same function as the eager model, at a fraction of the CPU time: BEV features
and frequency maps within 1e-5 (tested; 3e-6 on the packaged models), mixture parameters within
6e-6 except the mean headings, an ``atan2`` of the head's 2-vectors that amplifies rounding
where a vector is short (5e-5 rad).

    fast = optimize_for_inference(model)        # a new module; ``model`` is untouched
    bev = fast.encode(clouds)                    # as model.encode(clouds)

What it changes, and why each (measured per stage in ``benchmarks/RESULTS.md``, "Inference on
the CPU"):

- **BatchNorm folded** into the conv (or transposed conv) before it
  (:func:`torch.nn.utils.fusion.fuse_conv_bn_eval`; the BatchNorm becomes an ``Identity``):
  one op fewer per layer and one pass less over each feature map. It brings the paper's
  network from 1.22× to 1.15× its FLOP floor on two threads (1.16× to 1.09× on one).
- **Matrix products as matrix products** (:func:`as_matmuls`): a 1×1 conv is one ``addmm``
  over the cells of the channels-last map, and a transposed conv whose kernel equals its stride
  (the backbone's upsampling) one matmul to each cell's s × s patch and a rearrangement. On a
  50 × 50 map oneDNN's convolution costs 1.5–3× that (a 4 × 4 transposed conv: 190 → 70 µs).
- **The pillar encoder in three compiled loops** (:func:`pillar_canvas`, the kernels of
  :mod:`egonemo.model.pillar_kernels`), on the linear layer split into a part that varies
  within a pillar and one constant over it (:func:`~egonemo.model.pillars.split_pillar_weights`):
  each point needs 4 products per channel instead of 9, and the pillar means only once the
  pillar is complete. One loop finds each point's pillar (no point depends on another), one
  keeps each pillar's max of the point part (``np.fmax``: the ``a if a > b else b`` form becomes
  a masked vector store, slow on AMD's CPUs), one adds each pillar's constant part and the
  ReLU. The eager path on other devices builds the 9 decorated features with a dozen torch ops
  over all points (masks, ``index_add``, gathers, ``cat``), then a matmul and a
  ``scatter_reduce``: a 34k-point scan took ~6.5 ms that way, ~0.6 ms here on one core.

Tried and not kept (measured on this CPU, torch 2.13): ``torch.compile`` (inductor with
freezing) was slower than the folded eager model and 4e-2 off in the outputs; TorchScript's
``freeze`` + ``optimize_for_inference`` cannot script the backbone's ``interpolate``; oneDNN's
fused conv + ReLU (``torch.ops.mkldnn._convolution_pointwise``) was no faster at these sizes;
the pillar pass on two threads was slower than on one (torch's OpenMP workers spin after each
op and compete with it); keeping freed memory in glibc's heap (``mallopt``) was within the
noise of glibc's own adaptive threshold (a fixed 128 kB threshold is ~40 % slower); oneDNN's
own tensor layout with prepacked weights (``torch.utils.mkldnn.to_mkldnn``) was slower per conv
than channels-last (e.g. 187 → 299 µs); one pillar loop doing the cells and the scatter
together was 1.4× slower than two.

The inference form is for evaluation mode only: it has no BatchNorm left to train and its
pillar pass has no gradient. :class:`~egonemo.model.estimator.MoDEstimator` uses it by
default (``optimize=True``).
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from egonemo.model.bev import BEVGrid
from egonemo.model.network import EgoNeMo
from egonemo.model.pillar_kernels import finish_canvas, max_into_canvas, pillar_cells
from egonemo.model.pillars import PillarEncoder, check_cloud, split_pillar_weights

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


def as_matmuls(module: nn.Module) -> int:
    """Replace, in place, every 1×1 conv and every transposed conv whose kernel equals its
    stride in an ``nn.Sequential`` of ``module`` by the same map as one matrix product
    (:class:`PointwiseConv`, :class:`PatchConvTranspose`); returns how many.

    At the sizes of a BEV map (50 × 50 cells, 16–48 channels) oneDNN's convolution primitive
    costs 1.5–3× a matmul of the same FLOPs (measured in ``benchmarks/RESULTS.md``).
    """
    replaced = 0
    for seq in module.modules():
        if not isinstance(seq, nn.Sequential):
            continue
        for name, layer in seq._modules.items():
            fast: nn.Module | None = None
            if isinstance(layer, nn.ConvTranspose2d) and PatchConvTranspose.applies(layer):
                fast = PatchConvTranspose(layer)
            elif isinstance(layer, nn.Conv2d) and PointwiseConv.applies(layer):
                fast = PointwiseConv(layer)
            if fast is not None:
                seq._modules[name] = fast
                replaced += 1
    return replaced


def _plain(layer: nn.Conv2d | nn.ConvTranspose2d) -> bool:
    """No groups, dilation or padding: a conv whose cells do not mix beyond its kernel."""
    return (
        layer.groups == 1
        and tuple(layer.dilation) == (1, 1)
        and tuple(layer.padding) == (0, 0)
        and layer.padding_mode == "zeros"
    )


class PointwiseConv(nn.Module):
    """A 1×1, stride-1 conv (or transposed conv) as one ``addmm`` over the cells of a
    channels-last map: ``(B·H·W, C_in) @ (C_in, C_out)``."""

    def __init__(self, conv: nn.Conv2d | nn.ConvTranspose2d) -> None:
        super().__init__()
        if not self.applies(conv):
            raise ValueError(f"not a plain 1×1 stride-1 conv: {conv}")
        w = conv.weight.detach()[:, :, 0, 0]  # Conv2d (C_out, C_in); transposed (C_in, C_out)
        weight = w if isinstance(conv, nn.ConvTranspose2d) else w.T
        self.register_buffer("weight", weight.contiguous())  # (C_in, C_out)
        bias = conv.bias.detach() if conv.bias is not None else weight.new_zeros(weight.shape[1])
        self.register_buffer("bias", bias)

    @staticmethod
    def applies(conv: nn.Conv2d | nn.ConvTranspose2d) -> bool:
        """Whether ``conv`` is a plain 1×1 conv of stride 1 (that this class replaces)."""
        plain_t = not isinstance(conv, nn.ConvTranspose2d) or tuple(conv.output_padding) == (0, 0)
        one = tuple(conv.kernel_size) == (1, 1) and tuple(conv.stride) == (1, 1)
        return one and plain_t and _plain(conv)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W)`` → ``(B, C_out, H, W)``, channels-last."""
        weight: Tensor = self.weight  # type: ignore[assignment]
        b, c, h, w = x.shape
        cells = x.permute(0, 2, 3, 1).reshape(-1, c)  # a view when x is channels-last
        out = torch.addmm(self.bias, cells, weight)  # type: ignore[arg-type]
        return out.view(b, h, w, -1).permute(0, 3, 1, 2)


class PatchConvTranspose(nn.Module):
    """A transposed conv with kernel = stride (each input cell paints its own s × s patch) as
    one matmul ``(B·H·W, C_in) @ (C_in, s·s·C_out)`` and a rearrangement into the channels-last
    ``(B, C_out, s·H, s·W)`` map."""

    def __init__(self, conv: nn.ConvTranspose2d) -> None:
        super().__init__()
        if not self.applies(conv):
            raise ValueError(f"not a transposed conv with kernel = stride: {conv}")
        self.stride = conv.stride[0]
        c_in, c_out = conv.weight.shape[:2]
        weight = conv.weight.detach().permute(0, 2, 3, 1).reshape(c_in, -1)  # (C_in, s·s·C_out)
        self.register_buffer("weight", weight.contiguous())
        bias = conv.bias.detach() if conv.bias is not None else weight.new_zeros(c_out)
        self.register_buffer("bias", bias)

    @staticmethod
    def applies(conv: nn.ConvTranspose2d) -> bool:
        """Whether ``conv`` has a square kernel equal to its stride and nothing else."""
        k, s = tuple(conv.kernel_size), tuple(conv.stride)
        return k == s and k[0] == k[1] and tuple(conv.output_padding) == (0, 0) and _plain(conv)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W)`` → ``(B, C_out, s·H, s·W)``, channels-last."""
        weight: Tensor = self.weight  # type: ignore[assignment]
        b, c, h, w = x.shape
        s = self.stride
        patches = torch.mm(x.permute(0, 2, 3, 1).reshape(-1, c), weight)  # (B·H·W, s·s·C_out)
        out = patches.view(b, h, w, s, s, -1).permute(0, 1, 3, 2, 4, 5).reshape(b, h * s, w * s, -1)
        return out.add_(self.bias).permute(0, 3, 1, 2)  # type: ignore[arg-type]


class CompiledPillarEncoder(nn.Module):
    """:class:`~egonemo.model.pillars.PillarEncoder` in evaluation mode with its BatchNorm
    folded, as compiled loops (:func:`pillar_canvas`) on the CPU; on other devices, or with
    gradients, the encoder's own forward."""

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
            point_weight, pillar_weight = split_pillar_weights(weight.T.double())
        self.register_buffer("point_weight", point_weight.float().contiguous())  # (4, C)
        self.register_buffer("pillar_weight", pillar_weight.float().contiguous())  # (5, C)
        self.register_buffer("bias", bias.float())

    def forward(self, clouds: Sequence[Tensor]) -> Tensor:
        """B clouds ``(N_b, 3|4)`` in the base frame → ``(B, C, H, W)``, channels-last."""
        if len(clouds) == 0:
            raise ValueError("need at least one point cloud")
        point_weight: Tensor = self.point_weight  # type: ignore[assignment]
        if point_weight.device.type != "cpu" or torch.is_grad_enabled():
            return self.eager(clouds)  # type: ignore[no-any-return]
        n = self.grid.num_cells
        canvas = torch.empty(len(clouds), n, n, self.channels)  # (B, H, W, C); all written
        weights = (
            point_weight.numpy(),
            self.pillar_weight.numpy(),  # type: ignore[operator]
            self.bias.numpy(),  # type: ignore[operator]
        )
        for i, cloud in enumerate(clouds):
            check_cloud(i, cloud)
            points = cloud.detach().to("cpu", torch.float32).contiguous().numpy()
            out = canvas[i].view(n * n, self.channels).numpy()
            pillar_canvas(points, self.grid, self.z_range_m, *weights, out)
        return canvas.permute(0, 3, 1, 2)


def pillar_canvas(
    points: np.ndarray,
    grid: BEVGrid,
    z_range_m: tuple[float, float],
    point_weight: np.ndarray,
    pillar_weight: np.ndarray,
    bias: np.ndarray,
    canvas: np.ndarray,
) -> None:
    """The pillar encoder of one cloud into ``canvas (n·n, C)`` (every row written), compiled.

    ``points (N, 3|4)`` float32 (x, y, z[, intensity]) in the base frame; ``point_weight
    (4, C)``, ``pillar_weight (5, C)`` (:func:`split_pillar_weights`) and ``bias (C,)`` the
    linear layer with its BatchNorm folded in. Each kept point (inside the crop and the z
    range, finite) is mapped to C and max-reduced into its pillar; then each pillar gets its
    constant part, and the ReLU (an empty pillar reads 0), as in the eager encoder. The same
    float32 cell indices and means as :class:`~egonemo.model.pillars.FlatPoints` and
    :func:`~egonemo.model.pillars.decorate` (sums in point order, the mean as total / count), so
    a pillar gets exactly the eager path's points; the features differ by the order of their
    products (within 2e-6 on the packaged models). One thread: a second one, sharing the
    pillars, was slower (torch's OpenMP workers spin after each op and compete with it).
    """
    n = grid.num_cells
    half, cell = np.float32(grid.half_extent_m), np.float32(grid.cell_m)
    z_lo, z_hi = np.float32(z_range_m[0]), np.float32(z_range_m[1])
    pillar = np.empty(len(points), np.int32)
    local = np.empty((len(points), 4), np.float32)
    starts = np.array([0, len(points)])
    pillar_cells(points, starts, n, half, cell, z_lo, z_hi, pillar, local)
    count = np.zeros(n * n, np.float32)
    total = np.zeros((n * n, 3), np.float32)
    max_into_canvas(points, pillar, local, point_weight, canvas, count, total)
    finish_canvas(n, half, cell, pillar_weight, bias, canvas, count, total)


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
            as_matmuls(part)
    if fast.pillars is not None:
        fast.pillars = CompiledPillarEncoder(fast.pillars)  # type: ignore[assignment]
    return fast
