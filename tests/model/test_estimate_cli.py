from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from pypcd4 import PointCloud  # type: ignore[attr-defined]

from egonemo import MoDEstimator
from egonemo.cli import main
from egonemo.mixture import SWGMM
from egonemo.model.estimator import save_checkpoint
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig


@pytest.fixture
def files(tmp_path: Path, make_config: Callable[..., EgoNeMoConfig]) -> tuple[Path, Path]:
    cfg = make_config("motion-gs-freq-pni")
    ckpt = tmp_path / "model.ckpt"
    save_checkpoint(ckpt, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    rng = np.random.default_rng(0)
    points = (rng.uniform(-1, 1, (3000, 4)) * [10, 10, 1.5, 1]).astype(np.float32)
    scan = tmp_path / "scan.pcd"
    PointCloud.from_xyzi_points(points).save(scan)
    return ckpt, scan


def test_csv_export_is_the_field_on_a_grid(
    files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ckpt, scan = files
    out = tmp_path / "out" / "mod.csv"
    args = ["estimate", "--checkpoint", str(ckpt), "--scan", str(scan), "--out", str(out)]
    assert main([*args, "--device", "cpu", "--set", "step_m=1.0"]) == 0
    printed = capsys.readouterr().out
    assert "# resolved config (estimate)" in printed and "step_m: 1.0" in printed
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape == (100 * 3, 11)  # 10 × 10 positions of 1 m, K = 3
    xy, mix = SWGMM.from_cliff_rows(rows)
    assert xy.min() == pytest.approx(-4.5) and xy.max() == pytest.approx(4.5)
    points = PointCloud.from_path(scan).numpy(("x", "y", "z", "intensity"))
    field = MoDEstimator.from_checkpoint(ckpt).estimate(points)
    speed, heading = np.full(len(xy), 1.1), np.linspace(0, 6, len(xy))
    np.testing.assert_allclose(
        mix.log_prob(torch.tensor(speed), torch.tensor(heading)).numpy(),
        field.log_prob(xy, speed, heading),
        rtol=1e-4,
        atol=1e-4,  # the CSV keeps 6 significant digits
    )
    first = rows[:, :2] == rows[0, :2]
    assert np.allclose(rows[first.all(1), 10], field.frequency(rows[:1, :2])[0], atol=1e-5)


def test_npz_export(files: tuple[Path, Path], tmp_path: Path) -> None:
    ckpt, scan = files
    out = tmp_path / "mod.npz"
    args = ["estimate", "--checkpoint", str(ckpt), "--scan", str(scan), "--out", str(out)]
    assert main([*args, "--format", "npz", "--device", "cpu"]) == 0
    data = np.load(out)
    assert data["xy"].shape == (400, 2)
    assert data["weights"].shape == (400, 3) and data["cov"].shape == (400, 3, 2, 2)
    assert data["frequency_map"].shape == (100, 100)
    assert "motion-gs-freq-pni" in str(data["model_config"])


def test_errors_a_user_can_act_on(
    files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ckpt, scan = files
    out = str(tmp_path / "x.csv")
    assert main(["estimate", "--checkpoint", str(ckpt), "--data", "d", "--seq", "s",
                 "--frame", "0", "--out", out]) == 2  # fmt: skip
    assert "sequence 's' not found" in capsys.readouterr().err
    assert main(["estimate", "--checkpoint", str(ckpt), "--scan", "nope.pcd", "--out", out]) == 2
    assert "nope.pcd does not exist" in capsys.readouterr().err
    assert main(["estimate", "--checkpoint", "no.ckpt", "--scan", str(scan), "--out", out]) == 2
    assert "no.ckpt does not exist" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((0, 4)), "holds no points"),
        (np.full((50, 4), np.nan), "holds no finite point"),
        (np.array([[15.0, 0.0, 0.0, 1.0], [0.0, -30.0, 1.0, 1.0]]), "none of its 2 points lies"),
    ],
    ids=["empty", "all-nan", "outside-the-crop"],
)
def test_a_scan_without_usable_points_fails_instead_of_writing_a_map(
    files: tuple[Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    points: np.ndarray,
    message: str,
) -> None:
    ckpt, _ = files
    scan = tmp_path / "bad.pcd"
    PointCloud.from_xyzi_points(points.astype(np.float32)).save(scan)
    out = tmp_path / "mod.csv"
    args = ["estimate", "--checkpoint", str(ckpt), "--scan", str(scan), "--out", str(out)]
    assert main([*args, "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert "bad.pcd" in err and message in err
    assert not out.exists()
