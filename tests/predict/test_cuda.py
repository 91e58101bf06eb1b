"""Prediction with a map or inputs on CUDA: every method runs, and the results equal the CPU's.

Skipped without a GPU. ``egonemo predict --checkpoint`` loads the estimator with
``device="auto"``, so on a GPU machine its maps live on CUDA while the tracks are CPU arrays:
the case that once failed in CLiFF-LHMP (a CPU support mask met CUDA weights, and
``multinomial`` got a CPU generator).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from egonemo import cli
from egonemo.model.estimator import MoDEstimator
from egonemo.predict import GridField, HMPConfig, predict_trajectories
from egonemo.predict.baselines import (
    CliffLHMPConfig,
    cliff_lhmp,
    cliff_lhmp_rollouts,
    constant_velocity,
)

from .helpers import DT, diag_mixture, straight_walker

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
CUDA = torch.device("cuda")


def _field(device: torch.device) -> GridField:
    """A 2 × 2 grid of two-way flows over a 6 m square, its mixtures on ``device``."""
    mixes = [diag_mixture([0.6, 0.4], [1.0, 1.2], [0.3 + i, 2.5 - i], 0.2, 0.3) for i in range(4)]
    stacked = type(mixes[0])._from_parts(
        *(torch.stack([getattr(m, n) for m in mixes]).reshape(2, 2, -1) for n in
          ("log_weights", "mean_speed", "mean_heading", "std_speed", "std_heading", "rho")),
        mixes[0].windings,
    )  # fmt: skip
    return GridField(stacked.to(device=device), (-3.0, -3.0), 3.0)


def _obs() -> np.ndarray:
    return np.stack(
        [
            straight_walker(1.0, 0.2, start=(-2.0, -1.0)),
            straight_walker(1.4, 2.5, start=(1.0, 1.0)),
            straight_walker(0.8, 4.0, start=(2.0, -2.5)),  # leaves the map
        ]
    )


@pytest.mark.parametrize("backend", ["auto", "torch", "numba"])
def test_cliff_lhmp_with_a_cuda_map_and_cpu_tracks_equals_the_cpu_map(backend: str) -> None:
    cfg = CliffLHMPConfig(backend=backend)  # type: ignore[arg-type]
    on_gpu = cliff_lhmp_rollouts(_field(CUDA), torch.as_tensor(_obs()), DT, 10, 8, cfg)
    on_cpu = cliff_lhmp_rollouts(
        _field(torch.device("cpu")), torch.as_tensor(_obs()), DT, 10, 8, cfg
    )
    assert all(t.device.type == "cpu" for t in on_gpu)
    assert on_gpu.fallback.any()
    np.testing.assert_allclose(on_gpu.xy.numpy(), on_cpu.xy.numpy(), atol=1e-6)
    assert torch.equal(on_gpu.fallback, on_cpu.fallback)


@pytest.mark.parametrize("fallback", ["constant_velocity", "stop", "end"])
def test_cliff_lhmp_on_cuda_inputs_stays_on_cuda_and_equals_the_cpu(fallback: str) -> None:
    cfg = CliffLHMPConfig(fallback=fallback)  # type: ignore[arg-type]
    obs = torch.as_tensor(_obs())
    on_gpu = cliff_lhmp_rollouts(_field(CUDA), obs.to(CUDA), DT, 10, 8, cfg)  # auto: torch
    on_cpu = cliff_lhmp_rollouts(_field(torch.device("cpu")), obs, DT, 10, 8, cfg)
    assert all(t.device.type == "cuda" for t in on_gpu)
    np.testing.assert_allclose(on_gpu.xy.cpu().numpy(), on_cpu.xy.numpy(), atol=1e-6)
    # A generator on the GPU is accepted too (its stream is CUDA's own).
    gen = torch.Generator(device=CUDA).manual_seed(1)
    pred = cliff_lhmp(_field(CUDA), obs.to(CUDA), DT, 4, 3, cfg, gen)
    assert pred.device.type == "cuda" and pred.shape == (3, 3, 4, 2)


def test_constant_velocity_and_hmp_on_cuda_equal_the_cpu() -> None:
    obs = torch.as_tensor(_obs())
    cv = constant_velocity(None, obs.to(CUDA), DT, 6, 2)
    assert cv.device.type == "cuda"
    np.testing.assert_allclose(cv.cpu().numpy(), constant_velocity(None, obs, DT, 6, 2).numpy())
    cpu = predict_trajectories(_field(torch.device("cpu")), obs, DT, 8, 2)
    for cfg in (HMPConfig(), HMPConfig(backend="torch")):
        on_gpu = predict_trajectories(_field(CUDA), obs.to(CUDA), DT, 8, 2, cfg)
        np.testing.assert_allclose(on_gpu.cpu().numpy(), cpu.numpy(), atol=1e-6)
    mixed = predict_trajectories(_field(CUDA), obs, DT, 8, 2)  # CUDA map, CPU tracks
    np.testing.assert_allclose(mixed.numpy(), cpu.numpy(), atol=1e-6)


def test_predict_command_with_a_checkpoint_on_cuda(
    world: Path,
    checkpoint: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    devices: list[torch.device] = []
    load = MoDEstimator.from_checkpoint.__func__  # type: ignore[attr-defined]

    def recording(cls: type[MoDEstimator], path: Path, device: str = "cpu") -> MoDEstimator:
        est: MoDEstimator = load(cls, path, device)
        devices.append(est.device)
        return est

    monkeypatch.setattr(MoDEstimator, "from_checkpoint", classmethod(recording))
    out = tmp_path / "ade.csv"
    status = cli.main(
        ["predict", "--checkpoint", str(checkpoint), "--data", str(world), "--split", "unknown",
         "--method", "hmp", "cliff-lhmp", "cvm", "--horizons", "3", "6",
         "--set", "windows.future_steps=6", "--out", str(out)]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert [d.type for d in devices] == ["cuda"]  # device="auto" put the maps on the GPU
    lines = out.read_text().splitlines()
    assert len(lines) == 1 + 3 * 2  # header + 3 methods x 2 horizons
    values = [float(v) for line in lines[1:] for v in line.split(",")[3:7]]
    assert all(math.isfinite(v) for v in values)
