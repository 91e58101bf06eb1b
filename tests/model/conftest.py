"""Tiny configs shared by the model tests (narrow widths: everything trains in seconds)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import pytest
import torch

from egonemo.model.presets import (
    BackboneConfig,
    EgoNeMoConfig,
    FrequencyHeadConfig,
    MotionHeadConfig,
    OccupancyConfig,
    PillarConfig,
    preset,
)


def tiny_config(name: str = "motion-gs-freq-pni", input: str = "points") -> EgoNeMoConfig:
    """A preset with narrow layers, for tests."""
    cfg = preset(name, input=input)  # type: ignore[arg-type]
    model = dataclasses.replace(
        cfg.model,
        pillars=PillarConfig(channels=8, bn_momentum=0.1),
        occupancy=OccupancyConfig(stem_channels=(8,)),
        backbone=BackboneConfig(
            block_channels=(8, 8, 8), block_layers=(1, 1, 1), up_channels=8, out_channels=8
        ),
        motion_head=MotionHeadConfig(hidden=(16, 16)),
        frequency_head=None
        if cfg.model.frequency_head is None
        else FrequencyHeadConfig(channels=(8, 8, 8)),
    )
    return dataclasses.replace(cfg, model=model)


@pytest.fixture
def make_config() -> Callable[..., EgoNeMoConfig]:
    """``make_config(name, input)``: :func:`tiny_config` as a fixture."""
    return tiny_config


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)
