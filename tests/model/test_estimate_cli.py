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


def test_the_suffix_names_the_format_and_json_holds_the_npz_arrays(
    files: tuple[Path, Path], tmp_path: Path
) -> None:
    import json

    ckpt, scan = files
    base = ["estimate", "--checkpoint", str(ckpt), "--scan", str(scan), "--device", "cpu"]
    assert main([*base, "--out", str(tmp_path / "mod.npz")]) == 0  # no --format: the suffix
    npz = np.load(tmp_path / "mod.npz")
    assert main([*base, "--out", str(tmp_path / "mod.json")]) == 0
    doc = json.loads((tmp_path / "mod.json").read_text())
    assert doc["format"] == "egonemo-map-of-dynamics" and doc["version"] == 1
    for key in ("xy", "weights", "mean_speed_mps", "mean_heading_rad", "cov", "frequency"):
        np.testing.assert_allclose(np.array(doc[key]), npz[key], rtol=1e-6, err_msg=key)
    assert np.array(doc["frequency_map"]).shape == (100, 100)
    assert doc["model_config"]["name"] == "motion-gs-freq-pni"
    # --format overrides the suffix: CSV text in a .txt file.
    assert main([*base, "--out", str(tmp_path / "mod.txt"), "--format", "csv"]) == 0
    assert (tmp_path / "mod.txt").read_text().startswith("x,y,theta,rho,c_tt")


def test_outputs_are_checked_before_the_model_runs(
    files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import stat

    _, scan = files
    # A checkpoint that does not exist: any error about it would mean the model was reached.
    base = ["estimate", "--checkpoint", str(tmp_path / "absent.ckpt"), "--scan", str(scan)]
    locked = tmp_path / "locked.csv"
    locked.write_text("precious")
    locked.chmod(0o444)
    assert main([*base, "--out", str(locked)]) == 2
    err = capsys.readouterr().err
    assert "locked.csv is read-only and is not replaced" in err and "absent.ckpt" not in err
    assert locked.read_text() == "precious" and stat.S_IMODE(locked.stat().st_mode) == 0o444
    assert main([*base, "--out", str(tmp_path / "mod.xyz")]) == 2
    assert "its suffix .xyz names no format" in capsys.readouterr().err
    assert main([*base, "--out", str(scan / "mod.csv")]) == 2  # under a file: not writable
    assert "cannot write" in capsys.readouterr().err
    assert not list(tmp_path.glob("mod.*"))


def test_a_region_beyond_the_models_crop_is_refused(
    files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ckpt, scan = files
    out = tmp_path / "mod.csv"
    args = ["estimate", "--checkpoint", str(ckpt), "--scan", str(scan), "--out", str(out)]
    assert main([*args, "--device", "cpu", "--set", "region_m=30"]) == 2
    assert "region_m=30: the model maps the 20 m x 20 m around the sensor" in (
        capsys.readouterr().err
    )
    assert not out.exists()
    assert main([*args, "--device", "cpu", "--set", "region_m=20", "--set", "step_m=2"]) == 0
    assert len(np.loadtxt(out, delimiter=",", skiprows=1)) == 100 * 3


def test_print_config_needs_no_other_argument_and_help_lists_the_columns(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as done:
        main(["estimate", "--print-config"])
    assert done.value.code == 0 and "region_m: 10.0" in capsys.readouterr().out
    assert main(["estimate", "--out", "x.csv"]) == 2
    assert "give the scan: --scan FILE" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["estimate", "--help"])
    text = capsys.readouterr().out
    for column in ("observation_ratio", "motion_ratio", "c_tt", "rho", "theta", "frequency_map"):
        assert column in text
    assert "central 10 m at 0.5 m" in text and "the model covers 20 m" in text


def test_the_cli_says_when_the_floor_is_off_the_base_frame(
    files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ckpt, _ = files
    rng = np.random.default_rng(3)
    floor = np.column_stack([rng.uniform(-8, 8, (4000, 2)), np.zeros(4000)])  # floor at z = 0
    walls = np.column_stack(
        [rng.uniform(-8, 8, 2000), np.full(2000, 3.0), rng.uniform(0.0, 2.5, 2000)]
    )
    scan = tmp_path / "on-the-floor.npy"
    np.save(scan, np.column_stack([np.concatenate([floor, walls]), np.ones(6000)]))
    out = tmp_path / "mod.csv"
    args = ["estimate", "--checkpoint", str(ckpt), "--scan", str(scan), "--out", str(out)]
    assert main([*args, "--device", "cpu"]) == 0
    err = capsys.readouterr().err
    # One line in the CLI's own voice, with the fix; the map is still written.
    assert "egonemo estimate: warning: points: the floor is at z = " in err
    assert "expected about -0.74 m" in err and "--base-transform" in err
    assert "ScanFrameWarning" not in err and out.is_file()
