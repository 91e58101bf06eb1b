"""The geometry-only rule: fresh crowds on a recorded place's layout, and the world's config."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

from egonemo.config import load_config, save_config
from egonemo.errors import DataError
from egonemo.sim.rule import WORLD_CONFIG_FILE, load_world_config, rule_samples
from egonemo.sim.world import SimulateConfig, location_layout, plan_dataset


def _cfg() -> SimulateConfig:
    return load_config(
        SimulateConfig,
        overrides=["locations=1", "families=[corridor]", "crowd.warmup_s=2.0"],
    )


def test_rule_samples_are_fresh_crowds_on_the_recorded_layout() -> None:
    cfg = _cfg()
    specs, _ = plan_dataset(cfg)
    a = rule_samples(cfg, specs[0], runs=2, duration_s=6.0)
    assert len(a) > 0 and (a["speed_mps"] >= 0).all()
    layout, _ = location_layout(cfg, specs[0])  # the layout the recordings were made in
    assert shapely.contains_xy(layout.region.buffer(0.01), a["x"], a["y"]).all()
    # samples every 5 frames (3 Hz at 15 Hz) of two runs with their own track ids
    assert set(np.round(a["t_s"] * 3).astype(int)) <= set(range(0, 19))
    assert len({int(i) // 1_000_000 for i in a["track_id"]}) == 2
    np.testing.assert_array_equal(a, rule_samples(cfg, specs[0], runs=2, duration_s=6.0))
    # runs are independent: two batches of one run pool to the same samples
    batches = [rule_samples(cfg, specs[0], runs=1, duration_s=6.0, first_run=k) for k in (0, 1)]
    np.testing.assert_array_equal(a, np.concatenate(batches))


def test_rule_runs_last_as_long_as_the_recordings_and_redraw_the_hidden_style(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without a duration a run is as long as the world's recordings (samples at 3 Hz: the
    last within 1/3 s of the end); each run draws the place's style anew (here: which side
    people keep to, from a config that draws it)."""
    from dataclasses import replace

    from egonemo.sim import crowd as crowd_module

    cfg = replace(_cfg(), duration_s=3.0)
    specs, _ = plan_dataset(cfg)
    samples = rule_samples(cfg, specs[0], runs=1)
    assert 3.0 - 1 / 3 - 1e-9 <= samples["t_s"].max() < 3.0
    seen = []
    real = crowd_module.draw_style

    def spy(layout: Any, crowd: Any, rng: np.random.Generator) -> Any:
        style = real(layout, crowd, rng)
        seen.append(style.keep_sign)
        return style

    monkeypatch.setattr("egonemo.sim.rule.draw_style", spy)
    rule_samples(cfg, specs[0], runs=12, duration_s=0.2)
    assert len(seen) == 12 and len(set(seen)) == 3  # right, left and none all drawn


def test_world_config_round_trips_and_is_named_when_missing(tmp_path: Path) -> None:
    cfg = _cfg()
    save_config(cfg, tmp_path / WORLD_CONFIG_FILE)
    assert load_world_config(tmp_path) == cfg
    with pytest.raises(DataError, match=r"simulate\.yaml not found"):
        load_world_config(tmp_path / "nope")
