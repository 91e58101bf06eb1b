"""Typed configs: YAML round trip, layering, and errors that name the key."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest
import yaml

from egonemo.config import (
    ConfigError,
    config_hash,
    config_to_dict,
    config_to_yaml,
    field_docs,
    load_config,
    save_config,
)


@dataclass(frozen=True)
class OptimConfig:
    """Optimiser settings."""

    lr: float = 1e-3
    """Learning rate."""
    betas: tuple[float, float] = (0.9, 0.999)
    """Adam betas."""


@dataclass(frozen=True)
class TrainConfig:
    """A training run."""

    name: str = "run"
    """Name of the run."""
    epochs: int = 100
    """Number of epochs."""
    input: Literal["points", "occupancy"] = "points"
    """Encoder input."""
    out: Path | None = None
    """Output folder."""
    optim: OptimConfig = field(default_factory=OptimConfig)
    """Optimiser."""


def test_yaml_round_trip(tmp_path: Path) -> None:
    cfg = TrainConfig(
        name="a", epochs=3, input="occupancy", out=Path("x/y"), optim=OptimConfig(2e-4, (0.5, 0.6))
    )
    path = tmp_path / "cfg.yaml"
    save_config(cfg, path)
    text = path.read_text()
    assert "# Learning rate." in text and "# Optimiser." in text
    back = load_config(TrainConfig, path)
    assert back == cfg
    assert isinstance(back.optim.betas, tuple) and isinstance(back.out, Path)
    assert yaml.safe_load(config_to_yaml(back)) == config_to_dict(cfg)
    assert config_to_dict(cfg)["optim"] == {"lr": 2e-4, "betas": [0.5, 0.6]}


def test_layering_file_then_overrides(tmp_path: Path) -> None:
    path = tmp_path / "cfg.yaml"
    path.write_text("epochs: 7\noptim:\n  lr: 0.1\n")
    cfg = load_config(TrainConfig, path, ["optim.lr=3e-4", "name=b", "optim.betas=[0.1, 0.2]"])
    assert cfg == TrainConfig(name="b", epochs=7, optim=OptimConfig(lr=3e-4, betas=(0.1, 0.2)))
    # An int where a float is expected is fine; the default stays where nothing overrides it.
    assert load_config(TrainConfig, overrides=["optim.lr=1"]).optim.lr == 1.0
    assert load_config(TrainConfig) == TrainConfig()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["optim.lrr=1"], "unknown key 'optim.lrr'"),
        (["epoch=3"], "unknown key 'epoch'"),
        (["epochs=many"], "field 'epochs' expects int, got 'many'"),
        (["optim.lr=fast"], "field 'optim.lr' expects float"),
        (["input=lidar"], "field 'input'"),
        (["optim=3"], "'optim' is a section"),
        (["noequals"], "expected key=value"),
        (["epochs=true"], "field 'epochs' expects int"),
    ],
)
def test_bad_override_names_the_key(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_config(TrainConfig, overrides=overrides)


def test_bad_file_names_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("optim:\n  momentum: 0.9\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: unknown key 'optim\.momentum'"):
        load_config(TrainConfig, path)
    path.write_text("- a list\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_config(TrainConfig, path)
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(TrainConfig, tmp_path / "missing.yaml")


def test_configs_are_frozen_and_hash_is_stable() -> None:
    cfg = TrainConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.epochs = 3  # type: ignore[misc]
    assert config_hash(cfg) == config_hash(TrainConfig())
    assert config_hash(cfg) != config_hash(TrainConfig(epochs=99))


def test_field_docs_are_read_from_the_source() -> None:
    assert field_docs(TrainConfig) == {
        "name": "Name of the run.",
        "epochs": "Number of epochs.",
        "input": "Encoder input.",
        "out": "Output folder.",
        "optim": "Optimiser.",
    }


def test_a_packaged_config_is_found_by_name(tmp_path: Path) -> None:
    from egonemo.config import config_path, packaged_configs
    from egonemo.train.run import TrainConfig

    names = packaged_configs()
    assert {"cpu-recipe", "pretrained", "pretrained-canonical", "pretrained-world"} <= set(names)
    packaged = config_path("pretrained-canonical")
    assert packaged.name == "pretrained-canonical.yaml" and packaged.parent.name == "configs"
    assert config_path("pretrained-canonical.yaml") == packaged
    # The repository's configs/ is the packaged folder itself.
    repo = Path(__file__).parents[1] / "configs" / "pretrained-canonical.yaml"
    assert repo.read_bytes() == packaged.read_bytes()
    cfg = load_config(TrainConfig, "pretrained-canonical")
    assert cfg.run.init_from == "pretrained:egonemo-synth-v1"
    # world v3's fine-tune starts from the model of world v2, kept under its own name
    assert load_config(TrainConfig, "pretrained-v3").run.init_from == "pretrained:egonemo-synth-v2"
    # A file of that name in the working folder wins over the packaged one; a path is a path.
    local = tmp_path / "cpu-recipe.yaml"
    local.write_text("run:\n  max_epochs: 3\n")
    assert config_path(local) == local
    with pytest.raises(ConfigError, match=r"config nonesuch: no such file, nor a packaged config"):
        config_path("nonesuch")
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(TrainConfig, tmp_path / "missing" / "x.yaml")
