"""The package as a user installs it: a wheel, installed outside the source tree, runs the
packaged model and finds the packaged configs, with nothing read from the repository."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]


def corridor_scan() -> np.ndarray:
    """(N, 4) base-frame points of a 4 m wide corridor along x: floor 0.74 m below the origin,
    walls at y = ±2 m up to 2.5 m, intensity 0.3."""
    rng = np.random.default_rng(0)
    floor = np.column_stack(
        [rng.uniform(-9, 9, 6000), rng.uniform(-2, 2, 6000), np.full(6000, -0.74)]
    )
    walls = np.column_stack(
        [
            rng.uniform(-9, 9, 6000),
            np.where(rng.random(6000) < 0.5, -2.0, 2.0),
            rng.uniform(-0.74, 1.76, 6000),
        ]
    )
    xyz = np.concatenate([floor, walls]) + rng.normal(0, 0.01, (12000, 3))
    return np.column_stack([xyz, np.full(len(xyz), 0.3)]).astype(np.float32)


@pytest.mark.slow
def test_an_installed_wheel_runs_the_packaged_model_outside_the_source_tree(
    tmp_path: Path,
) -> None:
    uv = shutil.which("uv", path=str(Path(sys.executable).parent)) or shutil.which("uv")
    if uv is None:
        pytest.fail("uv (in the development lock) is needed to build and install the wheel")
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    build = [uv, "build", "--wheel", "--no-build-isolation", "--python", sys.executable]
    subprocess.run([*build, "--out-dir", str(wheels), str(ROOT)], check=True, capture_output=True)
    (wheel,) = wheels.glob("egonemo-*.whl")
    install = [uv, "pip", "install", "--no-deps", "--python", sys.executable, "--target"]
    subprocess.run([*install, str(site), str(wheel)], check=True, capture_output=True)
    work = tmp_path / "work"
    work.mkdir()
    np.save(work / "scan.npy", corridor_scan())
    env = {**os.environ, "PYTHONPATH": str(site), "OMP_NUM_THREADS": "1"}

    def run(*args: str) -> str:
        done = subprocess.run(
            [sys.executable, *args], cwd=work, env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        return done.stdout

    where = run("-c", "import egonemo, egonemo.pretrained as p; print(egonemo.__file__)")
    assert Path(where.strip()).is_relative_to(site)  # the wheel's copy, not the source tree
    printed = run("-m", "egonemo", "estimate", "--scan", "scan.npy", "--out", "mod.csv")
    assert "using the pretrained model egonemo-synth" in printed
    rows = np.loadtxt(work / "mod.csv", delimiter=",", skiprows=1)
    assert rows.shape[1] == 11 and len(rows) == 400 * 3  # 20 × 20 positions × K = 3
    np.testing.assert_allclose(rows[:, 8].reshape(-1, 3).sum(axis=1), 1.0, atol=1e-5)
    config = run("-m", "egonemo", "train", "--config", "pretrained-canonical", "--print-config")
    assert "init_from: 'pretrained:egonemo-synth-v1'" in config
