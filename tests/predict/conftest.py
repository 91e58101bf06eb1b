"""Fixtures shared by the prediction tests: a tiny synthetic world and a tiny checkpoint."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import egonemo
from egonemo.model.estimator import save_checkpoint
from egonemo.model.network import EgoNeMo
from egonemo.sim.world import SimulateConfig, simulate_dataset
from tests.train.test_train import TINY


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("world")
    cfg = egonemo.load_config(
        SimulateConfig,
        overrides=[
            f"out={out}", "locations=2", "sequences_per_location=1", "duration_s=10.0",
            "families=[corridor, plaza]", "lidar.azimuth_step_deg=1.0", "crowd.max_walkers=10",
        ],
    )  # fmt: skip
    simulate_dataset(cfg)
    return out


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from egonemo.config import load_config
    from egonemo.train.run import TrainConfig

    cfg = load_config(TrainConfig, overrides=TINY).experiment
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    torch.manual_seed(0)
    save_checkpoint(path, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    return path
