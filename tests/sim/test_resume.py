"""``egonemo simulate`` resumes where it stopped and guards a world made with other settings."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from egonemo.config import ConfigError
from egonemo.sim import world
from egonemo.sim.world import DONE_DIR, SimulateConfig, plan_dataset, simulate_dataset


def tiny(out: Path, **changes: object) -> SimulateConfig:
    cfg = SimulateConfig(
        out=str(out),
        locations=3,
        sequences_per_location=1,
        duration_s=0.3,
        seed=4,
        families=("lobby",),
    )
    return dataclasses.replace(cfg, **changes)


def files(root: Path) -> dict[str, bytes]:
    """Every data file of a world (not the resume markers) by relative path."""
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and DONE_DIR not in p.parts
    }


class Stop(Exception):
    pass


def test_an_interrupted_world_resumes_to_the_same_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    simulate_dataset(tiny(tmp_path / "whole"))
    cut = tiny(tmp_path / "cut")

    def stop_after_one(stats: object) -> None:
        raise Stop

    with pytest.raises(Stop):
        simulate_dataset(cut, progress=stop_after_one)
    assert len(world.finished_sequences(cut)) == 1
    simulated: list[str] = []
    real = world.simulate_sequence

    def counting(cfg: SimulateConfig, spec: world.SequenceSpec) -> world.SequenceStats:
        simulated.append(spec.name)
        return real(cfg, spec)

    monkeypatch.setattr(world, "simulate_sequence", counting)
    stats = simulate_dataset(cut)
    names = [s.name for s in plan_dataset(cut)[0]]
    assert len(simulated) == 2 and set(simulated) < set(names)  # the finished one is skipped
    assert [s.sequence for s in stats] == names and all(s.frames > 0 for s in stats)
    assert files(tmp_path / "cut") == files(tmp_path / "whole")


def test_a_world_of_another_config_is_refused_unless_forced(tmp_path: Path) -> None:
    simulate_dataset(tiny(tmp_path / "w"))
    before = files(tmp_path / "w")
    with pytest.raises(ConfigError, match=r"seed: 4 there, 5 here.*--force"):
        simulate_dataset(tiny(tmp_path / "w", seed=5))
    assert files(tmp_path / "w") == before  # nothing touched
    simulate_dataset(tiny(tmp_path / "w", seed=5, locations=1), force=True)
    simulate_dataset(tiny(tmp_path / "fresh", seed=5, locations=1))
    assert files(tmp_path / "w") == files(tmp_path / "fresh")  # no sequence of the old world


def test_workers_do_not_change_what_counts_as_the_same_world(tmp_path: Path) -> None:
    simulate_dataset(tiny(tmp_path / "w", locations=1))
    assert len(world.finished_sequences(tiny(tmp_path / "w", locations=1, workers=2))) == 1


@pytest.mark.slow
def test_simulate_killed_with_sigkill_resumes(tmp_path: Path) -> None:
    out = tmp_path / "w"
    argv = [sys.executable, "-m", "egonemo", "simulate", "--out", str(out), "--no-progress"]
    argv += [
        "--locations",
        "3",
        "--sequences-per-location",
        "1",
        "--duration-s",
        "0.3",
        "--seed",
        "4",
        "--set",
        "families=[lobby]",
    ]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while not list((out / DONE_DIR).glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = len(list((out / DONE_DIR).glob("*.json")))
    assert finished >= 1
    again = subprocess.run(argv, env=env, capture_output=True, text=True, check=True)
    if finished < 3:
        assert f"resuming: {finished} of 3 sequences" in again.stdout
    simulate_dataset(tiny(tmp_path / "whole"))
    assert files(out) == files(tmp_path / "whole")
