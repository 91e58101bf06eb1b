"""The two heads on the BEV features: motion (a mixture per queried position) and frequency.

MotionHead follows NeMo-map's head on EgoNeMo's features: the BEV map is read bilinearly at
any base-frame (x, y), an MLP ([128, 64], ReLU) maps the feature to the 6K raw mixture values
that :meth:`egonemo.mixture.SWGMM.from_raw` constrains. With ``heading="vector"`` (a deviation
from the paper's raw angle) each component's mean heading comes from a 2-vector (its angle,
``atan2``): a network under random rotations sees directions as vectors, and an angle read off
a vector is continuous where a raw angle must jump at 2π (Zhou et al., "On the continuity of
rotation representations in neural networks", CVPR 2019).

FrequencyHead is the paper's small CNN q(z) whose sigmoid is the frequency score; it returns
logits so that the BCE-type losses can use the stable log-sigmoid form.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
from torch import Tensor, nn

from egonemo.mixture import RAW_PER_COMPONENT, SWGMM
from egonemo.model.bev import BEVGrid, Padding, bilinear_sample
from egonemo.model.frame import FRAME_CHANNELS, FRAME_VECTOR_CHANNELS, frame_angle

HeadingParam = Literal["vector", "angle"]
"""How the motion head outputs a component's mean heading: a 2-vector or a raw angle."""

_HEADING = 2
"""Index of the heading field in a component's raw values (:data:`egonemo.mixture.RAW_FIELDS`)."""


def outputs_per_component(heading: HeadingParam) -> int:
    """Values the motion head's last layer gives per component (the vector takes one more)."""
    return RAW_PER_COMPONENT + (1 if heading == "vector" else 0)


def mixture_raw(
    out: Tensor, num_components: int, heading: HeadingParam, frame_rad: Tensor | None = None
) -> Tensor:
    """The motion MLP's output ``(..., K·P)`` as :meth:`SWGMM.from_raw`'s ``(..., 6K)``.

    With ``heading="vector"`` each component's values are those of
    :data:`~egonemo.mixture.RAW_FIELDS` with the heading replaced by two, (hx, hy), whose angle
    ``atan2(hy, hx)`` is the mean heading; with ``"angle"`` the output already is raw. With a
    local frame ``frame_rad (...)`` (:mod:`egonemo.model.frame`) the output's headings are
    relative to it and φ is added.
    """
    comp = out.reshape(*out.shape[:-1], num_components, outputs_per_component(heading))
    if heading == "vector":
        angle = torch.atan2(comp[..., _HEADING + 1], comp[..., _HEADING])
    else:
        angle = comp[..., _HEADING]
    if frame_rad is not None:
        angle = angle + frame_rad[..., None]
    after = _HEADING + (2 if heading == "vector" else 1)  # the fields after the heading
    raw = torch.cat([comp[..., :_HEADING], angle[..., None], comp[..., after:]], dim=-1)
    return raw.reshape(*out.shape[:-1], num_components * RAW_PER_COMPONENT)


class MotionHead(nn.Module):
    """BEV features ``(B, C, H, W)`` at positions ``(B, M, 2)`` → raw mixture ``(B, M, 6K)``."""

    def __init__(
        self,
        grid: BEVGrid,
        in_channels: int = 64,
        hidden: Sequence[int] = (128, 64),
        num_components: int = 3,
        init_mean_speed_mps: float = 1.0,
        heading: HeadingParam = "angle",
        frame: bool = False,
    ) -> None:
        """``frame``: the BEV map ends with the :data:`~egonemo.model.frame.FRAME_CHANNELS` of a
        local frame (counted in ``in_channels``); headings are then predicted relative to it,
        from the learnt features and the frame's invariants."""
        super().__init__()
        self.grid = grid
        self.num_components = num_components
        self.heading: HeadingParam = heading
        self.frame = frame
        layers: list[nn.Module] = []
        c = in_channels - (FRAME_VECTOR_CHANNELS if frame else 0)
        for width in hidden:
            layers += [nn.Linear(c, width), nn.ReLU(inplace=True)]
            c = width
        out = nn.Linear(c, outputs_per_component(heading) * num_components)
        with torch.no_grad():
            # Start near the bias (even weights, headings spread round the circle, σ = 0.5):
            # a sensible mixture everywhere, which the features then bend per position.
            out.weight.mul_(0.1)
            bias = SWGMM.raw_bias_init(num_components, init_mean_speed_mps)
            if heading == "vector":  # the same headings as unit vectors
                comp = bias.reshape(num_components, RAW_PER_COMPONENT)
                theta = comp[:, _HEADING]
                bias = torch.cat(
                    [
                        comp[:, :_HEADING],
                        torch.cos(theta)[:, None],
                        torch.sin(theta)[:, None],
                        comp[:, _HEADING + 1 :],
                    ],
                    dim=1,
                ).reshape(-1)
            out.bias.copy_(bias)
        layers.append(out)
        self.mlp = nn.Sequential(*layers)

    def forward(self, bev: Tensor, xy: Tensor, padding: Padding = "border") -> Tensor:
        """Raw values ``(B, M, 6K)`` for positions ``xy (B, M, 2)`` in the base frame."""
        inputs, frame_rad = self.split(bilinear_sample(bev, xy, self.grid, padding))  # (B, M, C)
        return mixture_raw(self.mlp(inputs), self.num_components, self.heading, frame_rad)

    def split(self, feats: Tensor) -> tuple[Tensor, Tensor | None]:
        """Features read at positions ``(..., C)`` → the MLP's inputs and the frame φ (rad)."""
        if not self.frame:
            return feats, None
        c = feats.shape[-1] - FRAME_CHANNELS
        vector = feats[..., c : c + FRAME_VECTOR_CHANNELS]
        inputs = torch.cat([feats[..., :c], feats[..., c + FRAME_VECTOR_CHANNELS :]], dim=-1)
        return inputs, frame_angle(vector)


class FrequencyHead(nn.Module):
    """BEV features ``(B, C, H, W)`` → frequency logits q ``(B, H, W)``; the score is σ(q).

    The paper's CNN has channels [128, 64, 64] and kernels [3, 3, 1] with two BatchNorm layers
    between its layers. Read here as three convs of those widths, BatchNorm + ReLU after the
    first two and ReLU after the third, then a 1×1 projection to the single logit.

    ``stride = 2`` (with the backbone's lean ``output_stride = 2``) runs the CNN on the features
    averaged over 2 × 2 cells and upsamples the logits bilinearly back to ``(H, W)``: a quarter
    of the cost, at the resolution the backbone computed its features anyway.
    """

    def __init__(
        self,
        in_channels: int = 64,
        channels: Sequence[int] = (128, 64, 64),
        kernels: Sequence[int] = (3, 3, 1),
        bn_momentum: float = 0.01,
        stride: int = 1,
    ) -> None:
        super().__init__()
        if len(channels) != len(kernels) or not channels:
            raise ValueError("frequency head: channels and kernels need one entry per layer")
        if stride not in (1, 2):
            raise ValueError(f"frequency head: stride must be 1 or 2, not {stride}")
        self.stride = stride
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
        if self.stride == 1:
            return self.cnn(bev)[:, 0]  # type: ignore[no-any-return]
        h, w = bev.shape[-2:]
        s = self.stride
        coarse = nn.functional.avg_pool2d(bev, s, ceil_mode=True)  # (B, C, ⌈H/s⌉, ⌈W/s⌉)
        logits = nn.functional.interpolate(
            self.cnn(coarse), scale_factor=s, mode="bilinear", align_corners=False
        )
        return logits[:, 0, :h, :w]
