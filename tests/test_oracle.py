"""The converged layout oracle on a one-place world: doubling runs, stopping, the yardsticks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from egonemo.config import load_config
from egonemo.data.records import ScanRecord
from egonemo.oracle import converged_oracle
from egonemo.sim.rule import rule_samples
from egonemo.sim.world import SimulateConfig, plan_dataset
from egonemo.yardsticks import SpeedFloor


def _world() -> SimulateConfig:
    return load_config(
        SimulateConfig,
        overrides=[
            "locations=1",
            "families=[corridor]",
            "duration_s=6.0",
            "crowd.warmup_s=2.0",
            "crowd.density_range_per_m2=[0.15, 0.15]",
        ],
    )


def _recording(cfg: SimulateConfig) -> list[ScanRecord]:
    """A "recording" of the place: a run no oracle run uses (index 10,000), as one scan whose
    base frame sits amid its walkers."""
    specs, _ = plan_dataset(cfg)
    s = rule_samples(cfg, specs[0], runs=1, first_run=10_000)
    xy = np.column_stack([s["x"], s["y"]])
    middle = np.median(xy[s["speed_mps"] >= 0.3], axis=0)
    pose = np.eye(4)
    pose[:2, 3] = middle
    return [
        ScanRecord(
            sequence=specs[0].name,
            frame_id=0,
            t_s=0.0,
            world_T_base=pose,
            points=np.zeros((0, 4), np.float32),
            sample_xy=(xy - middle).astype(np.float32),
            sample_speed_mps=s["speed_mps"].astype(np.float32),
            sample_heading_rad=s["heading_rad"].astype(np.float32),
            sample_t_s=s["t_s"],
            sample_track_id=s["track_id"],
            frequency=np.zeros((100, 100), np.float32),
            visibility=np.ones((100, 100), bool),
            occupancy=np.zeros((100, 100), bool),
            ground_z_m=-0.74,
        )
    ]


@pytest.mark.slow
def test_oracle_runs_double_until_the_share_settles_and_sits_between_floor_and_ceiling() -> None:
    cfg = _world()
    recs = _recording(cfg)
    moving = recs[0].sample_speed_mps[recs[0].sample_speed_mps >= 0.3]
    floor = SpeedFloor.fit(moving)
    seen = []
    result = converged_oracle(
        cfg, recs, floor, first_runs=2, tolerance=0.5, min_runs=4, progress=seen.append
    )
    assert [s.runs for s in result.steps] == [2, 4]  # doubled once, then moved < 50 points
    assert result.converged and result.runs == 4 and seen == result.steps
    assert result.places == 1 and result.scans == 1
    assert result.ceiling < result.floor  # the in-sample map knows the recording
    assert math.isfinite(result.oracle) and result.oracle > result.ceiling
    assert result.share == pytest.approx(
        (result.floor - result.oracle) / (result.floor - result.ceiling)
    )
    assert "runs per place, converged" in result.summary()
    capped = converged_oracle(cfg, recs, floor, first_runs=1, tolerance=0.0, max_runs=3)
    # a share that settles early does not stop the runs before min_runs
    early = converged_oracle(cfg, recs, floor, first_runs=1, tolerance=1.0, min_runs=4, max_runs=8)
    assert [s.runs for s in early.steps] == [1, 2, 4] and early.converged
    assert [s.runs for s in capped.steps] == [1, 2, 3] and not capped.converged
    assert math.isfinite(capped.oracle)


def test_oracle_refuses_scans_of_places_the_world_does_not_have() -> None:
    cfg = _world()
    from dataclasses import replace

    recs = [replace(_recording(cfg)[0], sequence="lab-03-2026-01-10_0")]
    with pytest.raises(ValueError, match="lab-03-2026-01-10"):
        converged_oracle(cfg, recs, SpeedFloor(1.0, 0.3))


def test_oracle_runs_kept_on_disk_are_not_simulated_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = _world()
    recs = _recording(cfg)
    floor = SpeedFloor(1.2, 0.3)
    first = converged_oracle(
        cfg, recs, floor, first_runs=1, max_runs=2, min_runs=1, cache_dir=tmp_path
    )
    assert len(list(tmp_path.rglob("*.npy"))) == 2  # runs 0-1 and 1-2 of the one place

    def no_simulation(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated again")

    monkeypatch.setattr("egonemo.oracle.rule_samples", no_simulation)
    again = converged_oracle(
        cfg, recs, floor, first_runs=1, max_runs=2, min_runs=1, cache_dir=tmp_path
    )
    assert again.steps == first.steps
