"""EgoNeMo, the network: scan → BEV features z → motion mixtures and frequency scores.

``EgoNeMo`` is a plain ``nn.Module`` so that training can wrap it thinly (Lightning or a bare
loop): ``forward(batch)`` returns :class:`Outputs`, :meth:`EgoNeMo.compute_losses` turns them
and the batch's targets into :class:`Losses`, and :meth:`EgoNeMo.training_losses` does both,
with grid sampling, for one training step.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

import torch
from torch import Tensor, nn

from egonemo.mixture import SWGMM
from egonemo.model.backbone import BEVBackbone
from egonemo.model.batch import Batch
from egonemo.model.bev import Padding, bilinear_sample
from egonemo.model.frame import FRAME_CHANNELS, FRAME_VECTOR_CHANNELS, local_frame
from egonemo.model.heads import FrequencyHead, MotionHead
from egonemo.model.losses import frequency_loss, heading_bin_cross_entropy, motion_nll
from egonemo.model.occupancy import OccupancyEncoder, occupancy_image
from egonemo.model.pillars import PillarEncoder
from egonemo.model.presets import LossConfig, ModelConfig
from egonemo.model.sampling import grid_sampling_mask
from egonemo.yardsticks import MOVING_MIN_SPEED_MPS


class Outputs(NamedTuple):
    """What one forward pass predicts for a batch."""

    bev: Tensor
    """``(B, C, H, W)`` BEV features z."""
    mixture: SWGMM
    """Batch shape ``(B, M)``: the SWGMM at each motion sample position."""
    frequency_logits: Tensor | None
    """``(B, H, W)`` q (the score is σ(q)); None for a model without a frequency head."""
    heading_logits: Tensor | None = None
    """``(B, M, bins)`` the auxiliary heading classifier's logits, when the model has one."""
    frame_rad: Tensor | None = None
    """``(B, M)`` the geometry frame φ at the motion samples (auxiliary headings are relative
    to it), when the model has a frame and an auxiliary classifier."""


class Losses(NamedTuple):
    """The loss terms of one batch (0-d tensors)."""

    total: Tensor
    """L_motion + weight · L_freq (+ the auxiliary heading term): what the optimiser minimises."""
    motion: Tensor
    """L_motion, the mixture NLL (nats per sample)."""
    frequency: Tensor
    """L_freq (0 when the preset has none)."""
    heading_aux: Tensor | None = None
    """The auxiliary heading cross-entropy (0 when not used)."""


class EgoNeMo(nn.Module):
    """Encoder (pillars or occupancy) → BEV backbone → motion head and frequency head."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.grid = cfg.grid
        self.pillars: PillarEncoder | None = None
        self.occupancy_encoder: OccupancyEncoder | None = None
        if cfg.input == "points":
            p = cfg.pillars
            self.pillars = PillarEncoder(cfg.grid, p.channels, p.z_range_m, p.bn_momentum)
            encoder_channels = p.channels
        else:
            self.occupancy_encoder = OccupancyEncoder(
                cfg.occupancy.stem_channels, cfg.backbone.bn_momentum
            )
            encoder_channels = self.occupancy_encoder.channels
        bb = cfg.backbone
        self.backbone = BEVBackbone(
            encoder_channels,
            bb.block_channels,
            bb.block_layers,
            bb.up_channels,
            bb.out_channels,
            bb.bn_momentum,
            bb.output_stride,
        )
        mh = cfg.motion_head
        self.feature_channels = bb.out_channels
        """Channels of the learnt BEV features; a geometry frame's channels follow them."""
        frame = mh.frame == "geometry"
        read = bb.out_channels + (FRAME_CHANNELS if frame else 0)
        self.motion_head = MotionHead(
            cfg.grid,
            read,
            mh.hidden,
            mh.num_components,
            mh.init_mean_speed_mps,
            mh.heading,
            frame,
        )
        self.heading_aux = (
            nn.Linear(read - (FRAME_VECTOR_CHANNELS if frame else 0), mh.heading_aux_bins)
            if mh.heading_aux_bins > 0
            else None
        )
        fh = cfg.frequency_head
        self.frequency_head = (
            None
            if fh is None
            else FrequencyHead(bb.out_channels, fh.channels, fh.kernels, stride=bb.output_stride)
        )
        # The convolutions run channels-last (NHWC), oneDNN's fast layout on CPUs; the values,
        # the state dict and the outputs are the same as in the default layout.
        for convs in (self.occupancy_encoder, self.backbone, self.frequency_head):
            if convs is not None:
                convs.to(memory_format=torch.channels_last)  # type: ignore[call-overload]

    @property
    def num_components(self) -> int:
        """K."""
        return self.cfg.motion_head.num_components

    # ------------------------------------------------------------------ stages

    def encode(self, inputs: Sequence[Tensor] | Tensor) -> Tensor:
        """BEV features ``(B, C, H, W)``.

        ``inputs``: B clouds ``(N_b, 3|4)`` in the base frame (either input kind: an occupancy
        model builds the occupancy images from them), or occupancy images ``(B, 1, H, W)``.
        """
        device = next(self.parameters()).device
        if isinstance(inputs, Tensor) and self.occupancy_encoder is None:
            raise ValueError(
                "this model takes point clouds (input: points), not an occupancy image"
            )
        # The occupancy image (an occupancy model's input, the geometry frame's source) is
        # built once from the points when either needs it.
        frame = self.cfg.motion_head.frame == "geometry"
        clouds = None if isinstance(inputs, Tensor) else inputs
        image = inputs if isinstance(inputs, Tensor) else None
        if clouds is not None and (self.pillars is None or frame):
            occ = self.cfg.occupancy
            image = occupancy_image(clouds, self.grid, occ.band_above_floor_m, occ.floor_quantile)
        with self.autocast(device):
            if self.pillars is not None and clouds is not None:
                pseudo = self.pillars(clouds)  # (B, C_p, H, W)
            else:
                assert self.occupancy_encoder is not None and image is not None
                pseudo = self.occupancy_encoder(image.to(device, memory_format=torch.channels_last))
            bev: Tensor = self.backbone(pseudo.contiguous(memory_format=torch.channels_last))
        features = bev.float()
        if not frame:
            return features
        assert image is not None
        mh = self.cfg.motion_head
        local = local_frame(
            image.to(device), self.grid.cell_m, mh.frame_axis_sigma_m, mh.frame_moment_sigma_m
        )  # (B, 7, H, W): the frame of the scans' occupancy (egonemo.model.frame)
        return torch.cat([features, local], dim=1)

    def motion(
        self, bev: Tensor, xy: Tensor, mask: Tensor | None = None, padding: Padding = "border"
    ) -> SWGMM:
        """Mixtures with batch shape ``(B, M)`` at positions ``xy (B, M, 2)``.

        Positions where ``mask (B, M)`` is False (padding) are read at the origin instead;
        ``padding``: the features outside the crop (:func:`~egonemo.model.bev.bilinear_sample`).
        """
        if mask is not None:
            xy = torch.where(mask[..., None], xy, torch.zeros_like(xy))
        raw = self.motion_head(bev, xy, padding)  # (B, M, 6K)
        return SWGMM.from_raw(raw, self.num_components)

    def frequency_logits(self, bev: Tensor) -> Tensor:
        """Frequency logits q ``(B, H, W)``."""
        if self.frequency_head is None:
            raise ValueError("this model has no frequency head (it was built for 'motion')")
        with self.autocast(bev.device):
            logits: Tensor = self.frequency_head(bev[:, : self.feature_channels])
        return logits.float()

    def autocast(self, device: torch.device) -> torch.autocast:
        """bfloat16 autocast for the convolutional parts when ``model.precision`` asks for it."""
        enabled = self.cfg.precision == "bfloat16" or (
            self.cfg.precision == "auto" and native_bfloat16(device.type)
        )
        return torch.autocast(device.type, dtype=torch.bfloat16, enabled=enabled)

    def frequency(self, bev: Tensor) -> Tensor:
        """Frequency scores σ(q) ``(B, H, W)`` in [0, 1]."""
        return torch.sigmoid(self.frequency_logits(bev))

    # ------------------------------------------------------------------ training

    def forward(self, batch: Batch) -> Outputs:
        # An occupancy model uses the batch's images when it has them; a points model ignores
        # them (batches may carry both).
        use_images = self.occupancy_encoder is not None and batch.occupancy is not None
        inputs = batch.occupancy if use_images else batch.points
        if inputs is None:
            raise ValueError("the batch has neither points nor occupancy images")
        bev = self.encode(inputs)
        mixture = self.motion(bev, batch.motion_xy, batch.motion_mask)
        logits = None if self.frequency_head is None else self.frequency_logits(bev)
        heading_logits, frame_rad = None, None
        if self.heading_aux is not None:
            xy = torch.where(batch.motion_mask[..., None], batch.motion_xy, 0.0)
            inputs, frame_rad = self.motion_head.split(bilinear_sample(bev, xy, self.grid))
            heading_logits = self.heading_aux(inputs)
        return Outputs(bev, mixture, logits, heading_logits, frame_rad)

    def compute_losses(self, outputs: Outputs, targets: Batch, cfg: LossConfig) -> Losses:
        """The preset's losses of ``outputs`` against the targets held by ``targets``."""
        motion = motion_nll(
            outputs.mixture,
            targets.motion_speed_mps,
            targets.motion_heading_rad,
            targets.motion_mask,
        )
        if cfg.frequency == "none":
            freq = torch.zeros_like(motion)
        else:
            if outputs.frequency_logits is None or targets.frequency_score is None:
                raise ValueError(
                    f"frequency loss {cfg.frequency!r} needs the model's frequency head and the "
                    "batch's frequency_score"
                )
            freq = frequency_loss(
                cfg.frequency,
                outputs.frequency_logits,
                targets.frequency_score,
                targets.visible,
                targets.frequency_valid,
            )
        total = motion + cfg.frequency_weight * freq
        aux = torch.zeros_like(motion)
        if cfg.heading_aux_weight > 0:
            if outputs.heading_logits is None:
                raise ValueError(
                    "loss.heading_aux_weight needs model.motion_head.heading_aux_bins > 0"
                )
            heading = targets.motion_heading_rad
            if outputs.frame_rad is not None:  # the classifier sees the frame's invariants only
                heading = heading - outputs.frame_rad
            aux = heading_bin_cross_entropy(
                outputs.heading_logits,
                heading,
                targets.motion_mask & (targets.motion_speed_mps >= MOVING_MIN_SPEED_MPS),
            )
            total = total + cfg.heading_aux_weight * aux
        return Losses(total, motion, freq, aux)

    def training_losses(
        self, batch: Batch, cfg: LossConfig, generator: torch.Generator | None = None
    ) -> Losses:
        """One training step's losses: grid sampling (if the preset has it), forward, losses."""
        if cfg.grid_sampling:
            keep = grid_sampling_mask(
                batch.motion_xy, batch.motion_mask, cfg.grid_sampling_cell_m, generator
            )
            batch = replace(batch, motion_mask=keep)
        return self.compute_losses(self(batch), batch, cfg)


@functools.cache
def native_bfloat16(device_type: str) -> bool:
    """Whether ``device_type`` multiplies bfloat16 in hardware (what ``precision: auto`` uses).

    CPUs: AMX tiles or AVX512-BF16 (torch.cpu's probes, private in torch 2.x, hence the
    fallback to False); CUDA: ``torch.cuda.is_bf16_supported``. Other devices: False.
    """
    if device_type == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    if device_type == "cpu":
        probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
        return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)
    return False
