"""The two heads on the BEV features: motion (a mixture per queried position) and frequency.

MotionHead follows NeMo-map's head on EgoNeMo's features: the BEV map is read bilinearly at
any base-frame (x, y), an MLP ([128, 64], ReLU) maps the feature to the 6K raw mixture values
that :meth:`egonemo.mixture.SWGMM.from_raw` constrains. FrequencyHead is the paper's small
CNN q(z) whose sigmoid is the frequency score; it returns logits so that the BCE-type losses
can use the stable log-sigmoid form.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from egonemo.mixture import RAW_PER_COMPONENT, SWGMM
from egonemo.model.bev import BEVGrid, bilinear_sample


class MotionHead(nn.Module):
    """BEV features ``(B, C, H, W)`` at positions ``(B, M, 2)`` → raw mixture ``(B, M, 6K)``."""

    def __init__(
        self,
        grid: BEVGrid,
        in_channels: int = 64,
        hidden: Sequence[int] = (128, 64),
        num_components: int = 3,
        init_mean_speed_mps: float = 1.0,
    ) -> None:
        super().__init__()
        self.grid = grid
        self.num_components = num_components
        layers: list[nn.Module] = []
        c = in_channels
        for width in hidden:
            layers += [nn.Linear(c, width), nn.ReLU(inplace=True)]
            c = width
        out = nn.Linear(c, RAW_PER_COMPONENT * num_components)
        with torch.no_grad():
            # Start near the bias (even weights, headings spread round the circle, σ = 0.5):
            # a sensible mixture everywhere, which the features then bend per position.
            out.weight.mul_(0.1)
            out.bias.copy_(SWGMM.raw_bias_init(num_components, init_mean_speed_mps))
        layers.append(out)
        self.mlp = nn.Sequential(*layers)

    def forward(self, bev: Tensor, xy: Tensor) -> Tensor:
        """Raw values ``(B, M, 6K)`` for positions ``xy (B, M, 2)`` in the base frame."""
        feats = bilinear_sample(bev, xy, self.grid)  # (B, M, C)
        return self.mlp(feats)  # type: ignore[no-any-return]


class FrequencyHead(nn.Module):
    """BEV features ``(B, C, H, W)`` → frequency logits q ``(B, H, W)``; the score is σ(q).

    The paper's CNN has channels [128, 64, 64] and kernels [3, 3, 1] with two BatchNorm layers
    between its layers. Read here as three convs of those widths, BatchNorm + ReLU after the
    first two and ReLU after the third, then a 1×1 projection to the single logit.
    """

    def __init__(
        self,
        in_channels: int = 64,
        channels: Sequence[int] = (128, 64, 64),
        kernels: Sequence[int] = (3, 3, 1),
        bn_momentum: float = 0.01,
    ) -> None:
        super().__init__()
        if len(channels) != len(kernels) or not channels:
            raise ValueError("frequency head: channels and kernels need one entry per layer")
        layers: list[nn.Module] = []
        c = in_channels
        for i, (width, k) in enumerate(zip(channels, kernels, strict=True)):
            last = i == len(channels) - 1
            layers.append(nn.Conv2d(c, width, k, padding=k // 2, bias=last))
            if not last:
                layers.append(nn.BatchNorm2d(width, eps=1e-3, momentum=bn_momentum))
            layers.append(nn.ReLU(inplace=True))
            c = width
        layers.append(nn.Conv2d(c, 1, 1))
        self.cnn = nn.Sequential(*layers)

    def forward(self, bev: Tensor) -> Tensor:
        """Logits ``(B, H, W)``."""
        return self.cnn(bev)[:, 0]  # type: ignore[no-any-return]
