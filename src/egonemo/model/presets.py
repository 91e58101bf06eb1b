"""Typed configs of the EgoNeMo model and its training, and the paper's named presets.

A preset is one of the paper's training variants (Table 2) combined with an input kind
(Table 5): ``preset("motion-gs-freq-pni", input="points")`` is "Ours",
``preset("motion", input="occupancy")`` is BFF*. Defaults are the paper's (§3, appendix B);
values the paper does not state are marked "(not in the paper)".
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from egonemo.config import ConfigError, check_number, check_numbers
from egonemo.model.bev import BEVGrid
from egonemo.model.heads import HeadingParam
from egonemo.model.losses import FrequencyLossKind

InputKind = Literal["points", "occupancy"]
CanonicalKind = Literal["none", "diagonal-walls"]
"""How a scan is turned before the network reads it (:mod:`egonemo.model.canonical`)."""

#: The paper's training variants, in the order of its Table 2.
PRESET_NAMES = (
    "motion",
    "motion-freq",
    "motion-gs-freq",
    "motion-gs-freq-pu",
    "motion-gs-freq-pni",
)


def _check_interval(key: str, bounds: tuple[float, float]) -> None:
    """A ``[lo, hi)`` range field: finite ends with ``lo < hi``."""
    check_numbers(key, bounds)
    if not bounds[0] < bounds[1]:
        raise ConfigError(f"{key}={list(bounds)}: expected lo < hi")


@dataclass(frozen=True)
class PillarConfig:
    """The PointPillars feature net (the ``points`` input)."""

    channels: int = 64
    """Features per pillar: the pseudo-image depth and the PFN's Linear width."""
    z_range_m: tuple[float, float] = (-3.0, 5.0)
    """Points with z outside [lo, hi) in the base frame are dropped (not in the paper; generous,
    as the floor is about 0.7 m below the base origin: it only removes stray returns)."""
    bn_momentum: float = 0.01
    """BatchNorm momentum of the PFN (PointPillars' 0.01: running stats settle in ~100 steps)."""

    def __post_init__(self) -> None:
        check_number("model.pillars.channels", self.channels, at_least=1)
        _check_interval("model.pillars.z_range_m", self.z_range_m)
        check_number("model.pillars.bn_momentum", self.bn_momentum, at_least=0.0, at_most=1.0)


@dataclass(frozen=True)
class OccupancyConfig:
    """The 2D occupancy-image input (the paper's BFF*, ``--input occupancy``)."""

    band_above_floor_m: tuple[float, float] = (0.3, 2.0)
    """A cell is occupied if any point lies this high above the floor: the band drops the
    ground and the ceiling, as the paper's occupancy maps do (the band is not in the paper)."""
    floor_quantile: float = 0.1
    """The floor height of a scan is the median z of its points below this z quantile (a
    heuristic: the lowest returns near the robot are mostly floor)."""
    stem_channels: tuple[int, ...] = (32, 64)
    """Widths of the 3×3 conv stem that replaces the pillars (not in the paper)."""

    def __post_init__(self) -> None:
        _check_interval("model.occupancy.band_above_floor_m", self.band_above_floor_m)
        check_number("model.occupancy.floor_quantile", self.floor_quantile, above=0.0, at_most=1.0)
        check_numbers("model.occupancy.stem_channels", self.stem_channels, at_least=1)


@dataclass(frozen=True)
class BackboneConfig:
    """The multi-scale 2D BEV CNN after the encoder (not in the paper, which only fixes its
    output: 100 × 100 × 64)."""

    block_channels: tuple[int, ...] = (64, 128, 256)
    """Widths of the blocks at strides 1, 2, 4, … (SECOND/PointPillars' [64, 128, 256])."""
    block_layers: tuple[int, ...] = (3, 5, 5)
    """3×3 convs per block (PointPillars' [3, 5, 5]); gives a 12.2 m receptive field."""
    up_channels: int = 64
    """Width of each block after upsampling back to full resolution."""
    out_channels: int = 64
    """Width of the BEV feature map z (the paper's 64)."""
    bn_momentum: float = 0.01
    """BatchNorm momentum of the backbone."""
    output_stride: int = 1
    """1: the pyramid starts at the BEV resolution (0.2 m). 2 (a lean CPU option, not the
    paper's): it starts at 0.4 m, its fused features are upsampled bilinearly to the 0.2 m grid
    for the motion head, and the frequency head runs at 0.4 m with its logits upsampled; the
    convolutions cost about a quarter."""

    def __post_init__(self) -> None:
        check_numbers("model.backbone.block_channels", self.block_channels, at_least=1)
        if self.output_stride not in (1, 2):
            raise ConfigError(f"model.backbone.output_stride={self.output_stride}: expected 1 or 2")
        check_numbers("model.backbone.block_layers", self.block_layers, non_empty=True, at_least=1)
        if len(self.block_channels) != len(self.block_layers):
            raise ConfigError(
                f"model.backbone.block_channels={list(self.block_channels)} and block_layers="
                f"{list(self.block_layers)}: expected one entry per block in each"
            )
        check_number("model.backbone.up_channels", self.up_channels, at_least=1)
        check_number("model.backbone.out_channels", self.out_channels, at_least=1)
        check_number("model.backbone.bn_momentum", self.bn_momentum, at_least=0.0, at_most=1.0)


@dataclass(frozen=True)
class MotionHeadConfig:
    """The MLP from a bilinearly read BEV feature to the SWGMM."""

    hidden: tuple[int, ...] = (128, 64)
    """Hidden widths, ReLU after each (the paper's [128, 64])."""
    num_components: int = 3
    """K, the mixture components per position (the paper's 3)."""
    init_mean_speed_mps: float = 1.0
    """Mean speed every component starts at (walking pace; not in the paper)."""
    heading: HeadingParam = "angle"
    """Mean headings from raw angles (``angle``, the paper's NeMo-map head) or from 2-vectors
    (``vector``, a deviation from the paper: continuous where a raw angle jumps at 2π)."""
    frame: Literal["base", "geometry"] = "base"
    """Headings in the base frame (``base``, the paper) or relative to a local frame read off
    the scan's occupancy (``geometry``: structure-tensor axis oriented by the local mass of
    structure, :mod:`egonemo.model.frame`; a deviation from the paper)."""
    frame_axis_sigma_m: float = 1.0
    """Gaussian scale of the geometry frame's structure tensor."""
    frame_moment_sigma_m: float = 1.5
    """Gaussian scale of the occupancy moment that orients the geometry frame."""
    heading_aux_bins: int = 0
    """Bins of an auxiliary heading classifier on the same BEV features (0: none, the paper's
    head; a deviation from the paper, trained by ``loss.heading_aux_weight``)."""

    def __post_init__(self) -> None:
        check_numbers("model.motion_head.hidden", self.hidden, at_least=1)
        check_number("model.motion_head.num_components", self.num_components, at_least=1)
        check_number(
            "model.motion_head.init_mean_speed_mps", self.init_mean_speed_mps, at_least=0.0
        )
        check_number("model.motion_head.frame_axis_sigma_m", self.frame_axis_sigma_m, above=0.0)
        check_number("model.motion_head.frame_moment_sigma_m", self.frame_moment_sigma_m, above=0.0)
        if self.heading_aux_bins != 0:
            check_number("model.motion_head.heading_aux_bins", self.heading_aux_bins, at_least=2)


@dataclass(frozen=True)
class FrequencyHeadConfig:
    """The CNN q(z) whose sigmoid is the frequency score."""

    channels: tuple[int, ...] = (128, 64, 64)
    """Conv widths (the paper's [128, 64, 64]); a 1×1 conv to one logit follows."""
    kernels: tuple[int, ...] = (3, 3, 1)
    """Conv kernel sizes (the paper's [3, 3, 1]); BatchNorm after all but the last."""

    def __post_init__(self) -> None:
        check_numbers("model.frequency_head.channels", self.channels, non_empty=True, at_least=1)
        check_numbers("model.frequency_head.kernels", self.kernels, at_least=1)
        if len(self.channels) != len(self.kernels) or any(k % 2 == 0 for k in self.kernels):
            raise ConfigError(
                f"model.frequency_head.channels={list(self.channels)}, kernels="
                f"{list(self.kernels)}: expected one odd kernel size per layer (the maps keep "
                "their size)"
            )


@dataclass(frozen=True)
class ModelConfig:
    """The network: input kind, BEV grid, encoder, backbone and heads."""

    input: InputKind = "points"
    """``points``: PointPillars on the LiDAR scan; ``occupancy``: a CNN on its 2D occupancy
    image (the paper's BFF* input)."""
    precision: Literal["float32", "bfloat16", "auto"] = "float32"
    """Arithmetic of the encoder, backbone and frequency head: ``bfloat16`` runs them under
    autocast (about 2.5× faster to train on CPUs with AMX, and on recent GPUs; about 7× slower
    on CPUs without bfloat16 instructions, e.g. AVX2-only ones); ``auto`` is bfloat16 where the
    device multiplies it natively (AMX or AVX512-BF16, a GPU with bfloat16) and float32
    elsewhere. The motion head, the geometry frame and every loss stay in float32."""
    grid: BEVGrid = field(default_factory=BEVGrid)
    """The BEV crop and cells (20 m, 0.2 m → 100 × 100)."""
    pillars: PillarConfig = field(default_factory=PillarConfig)
    """The pillar encoder (used when ``input`` is ``points``)."""
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    """The occupancy encoder (used when ``input`` is ``occupancy``)."""
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    """The 2D BEV backbone."""
    motion_head: MotionHeadConfig = field(default_factory=MotionHeadConfig)
    """The motion head."""
    frequency_head: FrequencyHeadConfig | None = field(default_factory=FrequencyHeadConfig)
    """The frequency head, or null for a model without one (the ``motion`` preset)."""
    canonical: CanonicalKind = "none"
    """``none``: the scan is read as recorded (the paper). ``diagonal-walls`` (a deviation
    from the paper): every scan, in training and at inference, is turned so that its dominant
    wall direction lies at 45° to the pillar grid, and the map is turned back
    (:mod:`egonemo.model.canonical`); training adds a random quarter turn."""


@dataclass(frozen=True)
class LossConfig:
    """What the training minimises: L_motion + frequency_weight · L_freq."""

    frequency: FrequencyLossKind = "pni"
    """Frequency loss: ``none``, ``bce`` (plain), ``pu`` (unbiased PU) or ``pni``."""
    frequency_weight: float = 1.0
    """Weight of the frequency loss against the motion NLL (not in the paper: 1)."""
    grid_sampling: bool = True
    """Grid sampling (GS): at most one motion sample per cell per scan and step."""
    grid_sampling_cell_m: float = 0.2
    """Cell side of grid sampling (not in the paper: the BEV cell)."""
    heading_aux_weight: float = 0.0
    """Weight of the auxiliary cross-entropy over heading bins of the moving samples (speed
    ≥ 0.3 m/s), which gives the encoder a gradient towards direction however broad the
    mixture is (a deviation from the paper; needs ``model.motion_head.heading_aux_bins``)."""
    heading_aux_steps: int = 0
    """Use the auxiliary loss only to warm up: its weight falls linearly from
    ``heading_aux_weight`` to 0 over this many steps (0: the full weight throughout)."""

    def __post_init__(self) -> None:
        check_number("loss.frequency_weight", self.frequency_weight, at_least=0.0)
        check_number("loss.grid_sampling_cell_m", self.grid_sampling_cell_m, above=0.0)
        check_number("loss.heading_aux_weight", self.heading_aux_weight, at_least=0.0)
        check_number("loss.heading_aux_steps", self.heading_aux_steps, at_least=0)


@dataclass(frozen=True)
class OptimConfig:
    """Optimiser and schedule (the paper's appendix B)."""

    optimizer: Literal["adamw"] = "adamw"
    """The optimiser (AdamW)."""
    lr: float = 1e-3
    """Learning rate."""
    weight_decay: float = 1e-5
    """AdamW weight decay."""
    batch_size: int = 8
    """Scans per batch."""
    epochs: int = 100
    """Training epochs."""
    schedule: Literal["constant", "cosine"] = "constant"
    """Learning rate over the run: ``constant`` (the paper states no schedule) or ``cosine``
    decay to ``lr_final_fraction · lr`` at the last step."""
    warmup_steps: int = 0
    """Steps of linear warm-up from 0 to ``lr`` (0: none)."""
    lr_final_fraction: float = 0.05
    """Where the cosine schedule ends, as a fraction of ``lr``."""
    ema_decay: float = 0.0
    """Exponential moving average of the weights with this decay per step (0: none, the
    paper). Validation, ``best.ckpt`` and the final weights then use the average."""

    def __post_init__(self) -> None:
        check_number("optim.lr", self.lr, above=0.0)
        check_number("optim.weight_decay", self.weight_decay, at_least=0.0)
        check_number("optim.batch_size", self.batch_size, at_least=1)
        check_number("optim.epochs", self.epochs, at_least=1)
        check_number("optim.warmup_steps", self.warmup_steps, at_least=0)
        check_number("optim.lr_final_fraction", self.lr_final_fraction, at_least=0.0, at_most=1.0)
        check_number("optim.ema_decay", self.ema_decay, at_least=0.0, below=1.0)


@dataclass(frozen=True)
class DataConfig:
    """Which scans are used and how they are augmented (the paper's appendix B)."""

    frame_stride: int = 20
    """Use every n-th LiDAR frame of a sequence as a training scan."""
    random_azimuth_rotation: bool = True
    """Rotate each training scan and its targets by a random yaw about the sensor."""
    train_sequences: tuple[str, ...] = ()
    """Train only on these sequences of the cache's train split (empty: on all of them); the
    paper's reduced-data "fewer locations" trains on the known test set's places only."""

    def __post_init__(self) -> None:
        check_number("data.frame_stride", self.frame_stride, at_least=1)


@dataclass(frozen=True)
class EgoNeMoConfig:
    """A full EgoNeMo training set-up; every checkpoint stores the resolved one."""

    name: str = "motion-gs-freq-pni"
    """The preset this config started from (informational)."""
    seed: int = 0
    """Seed of initialisation, shuffling, grid sampling and augmentation."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """The network."""
    loss: LossConfig = field(default_factory=LossConfig)
    """The losses."""
    optim: OptimConfig = field(default_factory=OptimConfig)
    """The optimiser."""
    data: DataConfig = field(default_factory=DataConfig)
    """Scan selection and augmentation."""

    def __post_init__(self) -> None:
        # Lightning's seed_everything (and numpy's legacy seeding) take an unsigned 32-bit seed.
        check_number("seed", self.seed, at_least=0, at_most=2**32 - 1)
        if self.loss.frequency != "none" and self.model.frequency_head is None:
            raise ConfigError(
                f"loss.frequency={self.loss.frequency!r} needs model.frequency_head (it is null)"
            )
        if self.loss.heading_aux_weight > 0 and self.model.motion_head.heading_aux_bins == 0:
            raise ConfigError(
                f"loss.heading_aux_weight={self.loss.heading_aux_weight} needs "
                "model.motion_head.heading_aux_bins >= 2 (it is 0)"
            )


def preset(name: str, input: InputKind = "points") -> EgoNeMoConfig:
    """One of the paper's variants (see :data:`PRESET_NAMES`) for an input kind."""
    variants: dict[str, tuple[FrequencyLossKind, bool]] = {
        "motion": ("none", False),
        "motion-freq": ("bce", False),
        "motion-gs-freq": ("bce", True),
        "motion-gs-freq-pu": ("pu", True),
        "motion-gs-freq-pni": ("pni", True),
    }
    if name not in variants:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESET_NAMES)}")
    if input not in ("points", "occupancy"):
        raise ValueError(f"unknown input {input!r}; choose points or occupancy")
    freq, gs = variants[name]
    model = ModelConfig(input=input)
    if freq == "none":
        model = dataclasses.replace(model, frequency_head=None)
    return EgoNeMoConfig(name=name, model=model, loss=LossConfig(frequency=freq, grid_sampling=gs))
