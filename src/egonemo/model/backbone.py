"""Multi-scale 2D BEV backbone: pseudo-image ``(B, C_in, H, W)`` → features ``(B, C_out, H, W)``.

A SECOND/PointPillars-style pyramid: block i runs at stride 2^i (its first 3×3 conv does the
downsampling, the rest keep the size), each block's output is brought back to full resolution
by a transposed conv with kernel = stride, the results are concatenated and a 1×1 conv mixes
them to ``out_channels``. Full resolution is kept because the motion head queries positions
at 0.2 m; the coarse blocks give each cell several metres of context (walls, doorways):
:func:`backbone_receptive_field_m` computes how many (61 cells = 12.2 m with the default
(3, 5, 5) layers at 0.2 m).

``output_stride = 2`` (a lean CPU option, not the paper's) runs the whole pyramid at half
resolution: the first block's first conv has stride 2, the blocks are brought back to that
resolution, fused there, and the fused map is upsampled bilinearly to the input resolution
(``align_corners=False``, so the coarse cell centres stay where they are in metres). The
heads still read a full-resolution map; the convolutions cost about a quarter.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from egonemo.model.bev import receptive_field


def conv_bn_relu(
    c_in: int, c_out: int, kernel: int = 3, stride: int = 1, momentum: float = 0.01
) -> nn.Sequential:
    """Conv (no bias, BN follows) → BatchNorm2d → ReLU, 'same' padding for odd kernels."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(c_out, eps=1e-3, momentum=momentum),
        nn.ReLU(inplace=True),
    )


class BEVBackbone(nn.Module):
    """Strides 1, 2, 4, … with upsampling and concatenation, out at the input resolution."""

    def __init__(
        self,
        in_channels: int,
        block_channels: Sequence[int] = (64, 128, 256),
        block_layers: Sequence[int] = (3, 5, 5),
        up_channels: int = 64,
        out_channels: int = 64,
        bn_momentum: float = 0.01,
        output_stride: int = 1,
    ) -> None:
        super().__init__()
        if len(block_channels) != len(block_layers) or not block_layers or min(block_layers) < 1:
            raise ValueError("block_channels and block_layers need one positive entry per block")
        if output_stride not in (1, 2):
            raise ValueError(f"output_stride must be 1 or 2, not {output_stride}")
        self.output_stride = output_stride
        self.blocks = nn.ModuleList()
        self.ups = nn.ModuleList()
        c_prev = in_channels
        for i, (c, n) in enumerate(zip(block_channels, block_layers, strict=True)):
            stride = output_stride if i == 0 else 2
            layers = [conv_bn_relu(c_prev, c, stride=stride, momentum=bn_momentum)]
            layers += [conv_bn_relu(c, c, momentum=bn_momentum) for _ in range(n - 1)]
            self.blocks.append(nn.Sequential(*layers))
            scale = 2**i
            self.ups.append(
                nn.Sequential(
                    nn.ConvTranspose2d(c, up_channels, scale, stride=scale, bias=False),
                    nn.BatchNorm2d(up_channels, eps=1e-3, momentum=bn_momentum),
                    nn.ReLU(inplace=True),
                )
            )
            c_prev = c
        self.fuse = conv_bn_relu(
            up_channels * len(block_layers), out_channels, kernel=1, momentum=bn_momentum
        )
        self.stride = output_stride * 2 ** (len(block_layers) - 1)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W)`` → ``(B, C_out, H, W)``.

        A BEV whose size is not a multiple of the coarsest stride (100 cells and stride 8) is
        padded with empty cells on its high sides and the output cropped back.
        """
        h, w = x.shape[-2:]
        pad_h, pad_w = -h % self.stride, -w % self.stride
        if pad_h or pad_w:
            x = nn.functional.pad(x, (0, pad_w, 0, pad_h))
        outs = []
        for block, up in zip(self.blocks, self.ups, strict=True):
            x = block(x)  # (B, c_i, H / (s·2^i), W / (s·2^i))
            outs.append(up(x))  # (B, up_channels, H / s, W / s)
        fused: Tensor = self.fuse(torch.cat(outs, dim=1))  # (B, C_out, H' / s, W' / s)
        s = self.output_stride
        if s == 1:
            return fused[..., :h, :w]
        # The coarse cells covering the input (ceil), then up to the input's cells.
        coarse = fused[..., : -(-h // s), : -(-w // s)]
        fine = nn.functional.interpolate(
            coarse, scale_factor=s, mode="bilinear", align_corners=False
        )
        return fine[..., :h, :w]


def backbone_receptive_field(block_layers: Sequence[int], output_stride: int = 1) -> int:
    """Receptive field in input cells of the coarsest path (3×3 convs; up/1×1 convs add
    nothing). With ``output_stride = 2`` it is that of one cell of the half-resolution map; the
    final bilinear upsampling blends two neighbours, which widens it by up to one cell of the
    coarsest block."""
    chain: list[tuple[int, int]] = []
    for i, n in enumerate(block_layers):
        chain.append((3, output_stride if i == 0 else 2))
        chain.extend([(3, 1)] * (n - 1))
    return receptive_field(chain)


def backbone_receptive_field_m(
    block_layers: Sequence[int], cell_m: float, output_stride: int = 1
) -> float:
    """The same in metres: e.g. (3, 5, 5) at 0.2 m → 61 cells = 12.2 m."""
    return backbone_receptive_field(block_layers, output_stride) * cell_m
