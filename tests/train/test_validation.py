"""Numbers of the train and model configs are checked when the config is made, with the key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from egonemo import cli
from egonemo.config import ConfigError, check_number, load_config
from egonemo.model.presets import EgoNeMoConfig
from egonemo.train.run import RunConfig, TrainConfig, resolve_train_config


@pytest.mark.parametrize(
    "value, bounds, message",
    [
        (-1.0, {"above": 0.0}, "k=-1.0: expected a finite number > 0"),
        (0, {"at_least": 1}, "k=0: expected an integer >= 1"),
        (1.0, {"at_least": 0.0, "below": 1.0}, "k=1.0: expected a finite number in [0, 1)"),
        (float("nan"), {"at_least": 0.0}, "k=nan: expected a finite number >= 0"),
        (float("inf"), {}, "k=inf: expected a finite number"),
        (1.5, {"above": 0.0, "at_most": 1.0}, "k=1.5: expected a finite number in (0, 1]"),
    ],
    ids=["not-positive", "zero-count", "open-upper-end", "nan", "inf", "over-the-top"],
)
def test_check_number_names_key_and_range(value: float, bounds: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        check_number("k", value, **bounds)


def test_check_number_accepts_the_ends_it_includes() -> None:
    check_number("k", 0.0, at_least=0.0, below=1.0)
    check_number("k", 1, at_least=1)
    check_number("k", 1.0, above=0.0, at_most=1.0)


@pytest.mark.parametrize(
    "override, message",
    [
        ("run.max_epochs=-1", "run.max_epochs=-1: expected an integer >= 1"),
        ("run.max_epochs=0", "run.max_epochs=0: expected an integer >= 1"),
        ("run.limit_scans=0", "run.limit_scans=0: expected an integer >= 1"),
        ("run.val_sequences=-1", "run.val_sequences=-1: expected an integer >= 0"),
        ("run.workers=-2", "run.workers=-2: expected an integer >= 0"),
        ("run.preprocess_workers=0", "run.preprocess_workers=0: expected an integer >= 1"),
        ("run.num_nodes=0", "run.num_nodes=0: expected an integer >= 1"),
        ("run.checkpoint_every_n_steps=-5", "run.checkpoint_every_n_steps=-5: expected"),
        ("run.devices=0", "run.devices=0: expected auto, a count >= 1"),
        ("run.devices=gpu0", "run.devices='gpu0': expected auto"),
        ("run.out=''", "run.out='': expected a run folder"),
        ("experiment.seed=-1", "seed=-1: expected an integer in [0, 4294967295]"),
        ("experiment.optim.lr=-0.001", "optim.lr=-0.001: expected a finite number > 0"),
        ("experiment.optim.lr=0", "optim.lr=0.0: expected a finite number > 0"),
        ("experiment.optim.lr=.inf", "optim.lr=inf: expected a finite number > 0"),
        ("experiment.optim.weight_decay=-1", "optim.weight_decay=-1.0: expected a finite number"),
        ("experiment.optim.batch_size=0", "optim.batch_size=0: expected an integer >= 1"),
        ("experiment.optim.epochs=0", "optim.epochs=0: expected an integer >= 1"),
        ("experiment.optim.warmup_steps=-1", "optim.warmup_steps=-1: expected an integer >= 0"),
        ("experiment.optim.ema_decay=1", "optim.ema_decay=1.0: expected a finite number in [0, 1)"),
        ("experiment.optim.lr_final_fraction=2", "optim.lr_final_fraction=2.0: expected"),
        ("experiment.loss.frequency_weight=.nan", "loss.frequency_weight=nan: expected"),
        ("experiment.loss.grid_sampling_cell_m=0", "loss.grid_sampling_cell_m=0.0: expected"),
        ("experiment.loss.heading_aux_weight=-1", "loss.heading_aux_weight=-1.0: expected"),
        ("experiment.loss.heading_aux_steps=-1", "loss.heading_aux_steps=-1: expected"),
        (
            "experiment.loss.heading_aux_weight=1",
            "loss.heading_aux_weight=1.0 needs model.motion_head.heading_aux_bins >= 2",
        ),
        ("experiment.data.frame_stride=0", "data.frame_stride=0: expected an integer >= 1"),
        (
            "experiment.model.motion_head.num_components=0",
            "model.motion_head.num_components=0: expected an integer >= 1",
        ),
        ("experiment.model.motion_head.hidden=[16, 0]", "model.motion_head.hidden[1]=0"),
        ("experiment.model.motion_head.init_mean_speed_mps=-1", "init_mean_speed_mps=-1.0"),
        ("experiment.model.motion_head.frame_axis_sigma_m=0", "frame_axis_sigma_m=0.0"),
        ("experiment.model.motion_head.frame_moment_sigma_m=-1", "frame_moment_sigma_m=-1.0"),
        ("experiment.model.motion_head.heading_aux_bins=1", "heading_aux_bins=1: expected"),
        ("experiment.model.pillars.channels=0", "model.pillars.channels=0: expected"),
        ("experiment.model.pillars.bn_momentum=1.5", "model.pillars.bn_momentum=1.5: expected"),
        ("experiment.model.pillars.z_range_m=[5, -3]", "model.pillars.z_range_m=[5.0, -3.0]"),
        ("experiment.model.occupancy.floor_quantile=0", "model.occupancy.floor_quantile=0.0"),
        ("experiment.model.occupancy.band_above_floor_m=[2, 2]", "band_above_floor_m=[2.0, 2.0]"),
        ("experiment.model.occupancy.stem_channels=[-8]", "stem_channels[0]=-8"),
        ("experiment.model.backbone.block_layers=[]", "model.backbone.block_layers=[]"),
        ("experiment.model.backbone.block_layers=[1, 0, 1]", "model.backbone.block_layers[1]=0"),
        ("experiment.model.backbone.block_channels=[8, 8]", "expected one entry per block"),
        ("experiment.model.backbone.up_channels=0", "model.backbone.up_channels=0"),
        ("experiment.model.backbone.out_channels=0", "model.backbone.out_channels=0"),
        ("experiment.model.backbone.bn_momentum=-0.1", "model.backbone.bn_momentum=-0.1"),
        ("experiment.model.frequency_head.channels=[]", "model.frequency_head.channels=[]"),
        ("experiment.model.frequency_head.kernels=[3, 2, 1]", "one odd kernel size per layer"),
        ("experiment.model.frequency_head.kernels=[3, 3]", "one odd kernel size per layer"),
    ],
)
def test_bad_number_is_a_config_error_naming_the_field(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        resolve_train_config("motion-gs-freq-pni", "points", None, [override])


@pytest.mark.parametrize(
    "overrides",
    [
        ["run.max_epochs=1", "run.limit_scans=1", "run.val_sequences=0", "run.workers=0"],
        ["run.checkpoint_every_n_steps=0", "run.devices=-1", "run.num_nodes=2"],
        ["run.devices=2"],
        ["run.devices='0,1'"],
        ["experiment.optim.ema_decay=0.999", "experiment.optim.lr_final_fraction=0"],
        ["experiment.optim.weight_decay=0", "experiment.loss.frequency_weight=0"],
        ["experiment.model.motion_head.heading_aux_bins=8", "experiment.loss.heading_aux_weight=1"],
        ["experiment.model.motion_head.hidden=[]", "experiment.model.occupancy.stem_channels=[]"],
        ["experiment.seed=4294967295"],
    ],
    ids=lambda o: "+".join(o),
)
def test_edge_values_that_make_sense_are_kept(overrides: list[str]) -> None:
    resolve_train_config("motion-gs-freq-pni", "points", None, overrides)


def test_the_shipped_recipe_and_every_default_are_valid() -> None:
    recipe = Path(__file__).parents[2] / "configs" / "cpu-recipe.yaml"
    assert load_config(TrainConfig, recipe).experiment.model.motion_head.heading_aux_bins == 8
    assert TrainConfig() == load_config(TrainConfig)
    assert RunConfig(devices="0,1").lightning_devices() == [0, 1]
    EgoNeMoConfig()


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--max-epochs", "-1"], "run.max_epochs=-1"),
        (["--max-epochs", "0"], "run.max_epochs=0"),
        (["--limit-scans", "0"], "run.limit_scans=0"),
        (["--workers", "-1"], "run.workers=-1"),
        (["--set", "experiment.optim.lr=-1"], "optim.lr=-1.0"),
        (["--set", "experiment.optim.batch_size=0"], "optim.batch_size=0"),
        (["--set", "experiment.model.motion_head.num_components=0"], "num_components=0"),
    ],
    ids=["epochs-negative", "epochs-zero", "limit-scans", "workers", "lr", "batch", "components"],
)
def test_cli_refuses_bad_numbers_before_writing_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], named: str
) -> None:
    data = tmp_path / "data"
    data.mkdir()
    out = tmp_path / "run"
    assert cli.main(["train", "--data", str(data), "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert named in err and "expected" in err and "Traceback" not in err
    assert not out.exists()
