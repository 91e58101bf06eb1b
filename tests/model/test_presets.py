from __future__ import annotations

import dataclasses

import pytest

from egonemo.config import ConfigError, config_from_dict, config_to_dict, field_docs, load_config
from egonemo.model.presets import PRESET_NAMES, EgoNeMoConfig, preset


@pytest.mark.parametrize(
    "name, frequency, gs",
    [
        ("motion", "none", False),
        ("motion-freq", "bce", False),
        ("motion-gs-freq", "bce", True),
        ("motion-gs-freq-pu", "pu", True),
        ("motion-gs-freq-pni", "pni", True),
    ],
)
@pytest.mark.parametrize("input", ["points", "occupancy"])
def test_presets_match_the_paper_variants(name: str, frequency: str, gs: bool, input: str) -> None:
    cfg = preset(name, input=input)  # type: ignore[arg-type]
    assert cfg.name == name
    assert cfg.model.input == input
    assert cfg.loss.frequency == frequency
    assert cfg.loss.grid_sampling is gs
    assert (cfg.model.frequency_head is None) == (frequency == "none")
    # Round trip through plain data, as a checkpoint stores it.
    assert config_from_dict(EgoNeMoConfig, config_to_dict(cfg)) == cfg


def test_paper_defaults() -> None:
    cfg = preset("motion-gs-freq-pni")
    assert PRESET_NAMES[-1] == "motion-gs-freq-pni"
    assert (cfg.optim.optimizer, cfg.optim.lr, cfg.optim.weight_decay) == ("adamw", 1e-3, 1e-5)
    assert (cfg.optim.batch_size, cfg.optim.epochs) == (8, 100)
    assert cfg.data.frame_stride == 20 and cfg.data.random_azimuth_rotation
    assert cfg.model.grid.num_cells == 100 and cfg.model.grid.cell_m == 0.2
    assert cfg.model.backbone.out_channels == 64 and cfg.model.pillars.channels == 64
    assert cfg.model.motion_head.hidden == (128, 64) and cfg.model.motion_head.num_components == 3
    assert cfg.model.frequency_head is not None
    assert cfg.model.frequency_head.channels == (128, 64, 64)
    assert cfg.model.frequency_head.kernels == (3, 3, 1)


def _dataclasses(cls: type) -> list[type]:
    found = [cls]
    for f in dataclasses.fields(cls):
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        if dataclasses.is_dataclass(default):
            found += _dataclasses(type(default))
    return found


def test_every_field_has_a_docstring() -> None:
    for cls in _dataclasses(EgoNeMoConfig):
        docs = field_docs(cls)
        missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)]
        assert not missing, f"{cls.__name__} fields without a docstring: {missing}"


def test_overrides_and_errors() -> None:
    cfg = load_config(EgoNeMoConfig, overrides=["loss.frequency=pu", "optim.lr=0.0003"])
    assert cfg.loss.frequency == "pu" and cfg.optim.lr == 0.0003
    with pytest.raises(ConfigError, match=r"loss\.frequency"):
        load_config(EgoNeMoConfig, overrides=["loss.frequency=focal"])
    with pytest.raises(ConfigError, match="frequency_head"):
        load_config(EgoNeMoConfig, overrides=["model.frequency_head=null"])
    with pytest.raises(ConfigError, match=r"output_stride=3: expected 1 or 2"):
        load_config(EgoNeMoConfig, overrides=["model.backbone.output_stride=3"])
    with pytest.raises(ValueError, match="unknown preset"):
        preset("ours")
    with pytest.raises(ValueError, match="unknown input"):
        preset("motion", input="lidar")  # type: ignore[arg-type]
