"""``egonemo benchmark`` end to end on a tiny synthetic world, and its resume."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import shutil
from pathlib import Path

import pytest
import torch

import egonemo
from egonemo.baselines.nemo import NeMoConfig
from egonemo.benchmark import BenchmarkConfig, run_benchmark
from egonemo.benchmark import run as bench_run
from egonemo.benchmark.runs import RunSpec, train_run
from egonemo.evaluate import FLOOR
from egonemo.model.estimator import save_checkpoint
from egonemo.model.network import EgoNeMo
from egonemo.sim.world import SimulateConfig, simulate_dataset
from tests.train.test_train import TINY


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four places: two train (one also has a known-location test), a new corridor, a café."""
    out = tmp_path_factory.mktemp("world")
    cfg = egonemo.load_config(
        SimulateConfig,
        overrides=[
            f"out={out}", "locations=4", "sequences_per_location=2", "duration_s=10.0",
            "families=[corridor, plaza, cafe]", "splits.test_known_fraction=0.5",
            "splits.test_families=[cafe]", "lidar.azimuth_step_deg=1.0", "crowd.max_walkers=12",
        ],
    )  # fmt: skip
    simulate_dataset(cfg)
    return out


def tiny_checkpoints(folder: Path) -> dict[str, Path]:
    """An untrained tiny model per input kind (the tables need a model, not a good one)."""
    from egonemo.config import load_config
    from egonemo.train.run import TrainConfig

    out = {}
    for kind in ("points", "occupancy"):
        cfg = load_config(TrainConfig, overrides=[*TINY, f"experiment.model.input={kind}"])
        torch.manual_seed(0)
        out[kind] = folder / f"tiny-{kind}.pt"
        save_checkpoint(out[kind], EgoNeMo(cfg.experiment.model), cfg.experiment, seed=0, step=0)
    return out


def quick_config(world: Path, out: Path) -> BenchmarkConfig:
    return BenchmarkConfig(
        data=str(world),
        out=str(out),
        quick=True,
        presets=("motion", "motion-gs-freq-pni"),
        reduced_presets=("motion-gs-freq-pni",),
        nemo=NeMoConfig(max_steps=40),
        horizons=(3, 6),
    )


def test_every_table_with_finite_numbers_and_a_resume(
    world: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    made = tiny_checkpoints(tmp_path)
    trained: list[RunSpec] = []

    def fake_train(spec: RunSpec, cfg: BenchmarkConfig, cache: Path, out: Path, chosen: object):
        trained.append(spec)
        path = out / "runs" / f"{spec.name}.pt"
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            shutil.copy(made[spec.input], path)
        return path

    monkeypatch.setattr(bench_run, "train_run", fake_train)
    cfg = quick_config(world, tmp_path / "bench")
    result = run_benchmark(cfg)
    keys = {t.key for t in result.tables}
    assert {"existing", "presets", "sense", "reduced", "zones-nll", "zones-20", "inputs"} <= keys
    sense = next(t for t in result.tables if t.key == "sense")
    heading = [j for j, c in enumerate(sense.columns) if c.metric == "nll_heading_moving"]
    assert heading and all(
        sense.mean(FLOOR, j) == pytest.approx(math.log(2 * math.pi)) for j in heading
    )  # the floor's heading is uniform
    covers = [c for c in sense.columns if c.metric.startswith("heading_cover")]
    assert {c.target for c in covers} == {0.5, 0.9} and all(c.percent for c in covers)
    assert "trajectories-test_unknown" in keys and "trajectories-known_star" in keys
    assert "occlusion" in keys or not any("static" in r for r in result.reused)
    existing = next(t for t in result.tables if t.key == "existing")
    for row in ("NeMo-map", "CLiFF-map", "BFF (on-site)", "BFF* (2D occupancy)", "Ours"):
        assert row in existing.rows
        assert any(math.isfinite(existing.mean(row, j)) for j in range(len(existing.columns)))
    # The site maps exist only at known places: no unknown-split value.
    unknown = [j for j, c in enumerate(existing.columns) if c.split == "test_unknown"]
    assert unknown and all(not existing.values.get(("NeMo-map", j)) for j in unknown)
    # Every place of the reduced table trained on what it says.
    assert {s.training for s in trained} == {"full", "fewer locations", "shorter durations"}
    md = result.markdown.read_text()
    assert "Table 1" in md and "Known*" in md and "## Commands" in md
    rows = list(csv.DictReader(io.StringIO(result.csv.read_text())))
    assert rows and all(r["n"] == "0" or math.isfinite(float(r["mean"])) for r in rows)
    assert "<table>" in result.html.read_text()
    assert (tmp_path / "bench" / "cliff").is_dir()  # the built CLiFF-maps, as CSV

    # A rerun with nothing changed computes nothing; a changed NeMo setting redoes its cell.
    again = run_benchmark(cfg)
    assert again.computed == [] and len(again.reused) == len(result.computed)
    changed = dataclasses.replace(cfg, nemo=NeMoConfig(max_steps=41))
    third = run_benchmark(changed)
    assert third.computed == ["sites-s0"]


def test_a_run_trains_once_and_is_reused(world: Path, tmp_path: Path) -> None:
    cfg = quick_config(world, tmp_path)
    from egonemo.datasets import ensure_cache

    cache = ensure_cache(world, tmp_path / "cache", progress=False)
    spec = RunSpec("motion", "points", 0)
    overrides = tuple(t for t in TINY if not t.startswith("run."))
    cfg = dataclasses.replace(cfg, network="paper", train_overrides=overrides)
    best = train_run(spec, cfg, cache, tmp_path, ())
    assert best.is_file() and (best.parent.parent / "COMPLETE").is_file()
    stamp = best.stat().st_mtime_ns
    assert train_run(spec, cfg, cache, tmp_path, ()) == best
    assert best.stat().st_mtime_ns == stamp  # reused, not retrained


def test_sit_scenes_are_scored_by_name(world: Path, tmp_path: Path) -> None:
    """``--sit``: a SiT dataset joins as the never-trained ``SiT`` column, scenes by name."""
    from egonemo.benchmark.run import prepare
    from egonemo.errors import EgonemoError
    from tests.data.test_sit import _write_scene

    _write_scene(tmp_path / "sit")
    cfg = dataclasses.replace(quick_config(world, tmp_path / "b"), sit=str(tmp_path / "sit"))
    ctx = prepare(dataclasses.replace(cfg, sit_scenes=("Cafeteria_1",)))
    assert {r.sequence for r in ctx.by_split["sit"]} == {"Cafeteria_1"}
    assert {r.sequence for r in ctx.train}.isdisjoint({"Cafeteria_1"})  # never trained on
    with pytest.raises(EgonemoError, match="no scans"):
        prepare(dataclasses.replace(cfg, sit_scenes=("Corridor_1",)))
