"""The EgoNeMo model: BEV encoder (pillars or occupancy), backbone, heads, losses, presets.

Read in this order: :mod:`~egonemo.model.bev` (the grid), :mod:`~egonemo.model.pillars`,
:mod:`~egonemo.model.backbone`, :mod:`~egonemo.model.heads`, :mod:`~egonemo.model.network`,
:mod:`~egonemo.model.losses`, :mod:`~egonemo.model.presets`, :mod:`~egonemo.model.estimator`.
"""

from __future__ import annotations

from egonemo.model.augment import random_yaw, rotate_sample
from egonemo.model.batch import Batch, ScanSample, collate
from egonemo.model.bev import BEVGrid
from egonemo.model.network import EgoNeMo, Losses, Outputs
from egonemo.model.presets import PRESET_NAMES, EgoNeMoConfig, LossConfig, ModelConfig, preset

__all__ = [
    "PRESET_NAMES",
    "BEVGrid",
    "Batch",
    "EgoNeMo",
    "EgoNeMoConfig",
    "LossConfig",
    "Losses",
    "ModelConfig",
    "Outputs",
    "ScanSample",
    "collate",
    "preset",
    "random_yaw",
    "rotate_sample",
]
