"""Scans as users have them (.pcd, .npy, KITTI .bin; a sensor pose) and the packaged models."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from pypcd4 import PointCloud  # type: ignore[attr-defined]

from egonemo import MoDEstimator, pretrained
from egonemo.cli import main
from egonemo.data.user_scan import (
    NOMINAL_BASE_HEIGHT_M,
    base_T_sensor_from,
    read_matrix,
    read_scan,
    to_base_frame,
)
from egonemo.errors import CheckpointError, DataError
from egonemo.model.estimator import save_checkpoint
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig

POINTS = np.array([[1.0, 2.0, 0.5, 7.0], [-3.0, 0.25, -0.75, 0.0], [4.0, -1.0, 1.0, 255.0]])


def test_three_formats_read_the_same_points(tmp_path: Path) -> None:
    pts = POINTS.astype(np.float32)
    PointCloud.from_xyzi_points(pts).save(tmp_path / "a.pcd")
    np.save(tmp_path / "a.npy", POINTS)  # float64, any numeric dtype is read
    (tmp_path / "a.bin").write_bytes(pts.astype("<f4").tobytes())
    for name in ("a.pcd", "a.npy", "a.bin"):
        got = read_scan(tmp_path / name)
        assert got.dtype == np.float32 and got.shape == (3, 4)
        np.testing.assert_array_equal(got, pts)
    np.save(tmp_path / "xyz.npy", POINTS[:, :3])
    np.testing.assert_array_equal(read_scan(tmp_path / "xyz.npy")[:, 3], 0.0)


def test_non_finite_points_are_dropped_and_bad_files_named(tmp_path: Path) -> None:
    with_nan = POINTS.copy()
    with_nan[1, 2] = np.nan
    np.save(tmp_path / "n.npy", with_nan)
    assert len(read_scan(tmp_path / "n.npy")) == 2
    np.save(tmp_path / "all.npy", np.full((4, 4), np.inf))
    with pytest.raises(DataError, match=r"all.npy holds no finite point \(4 rows\)"):
        read_scan(tmp_path / "all.npy")
    (tmp_path / "short.bin").write_bytes(b"\0" * 20)
    with pytest.raises(DataError, match=r"short\.bin: 20 bytes is not a whole number"):
        read_scan(tmp_path / "short.bin")
    np.save(tmp_path / "flat.npy", np.zeros(12))
    with pytest.raises(DataError, match=r"flat.npy: expected an \(N, 3\)"):
        read_scan(tmp_path / "flat.npy")
    (tmp_path / "scan.las").write_bytes(b"x")
    with pytest.raises(DataError, match=r"unknown format \.las"):
        read_scan(tmp_path / "scan.las")
    with pytest.raises(DataError, match=r"nope\.bin does not exist"):
        read_scan(tmp_path / "nope.bin")


def test_a_base_height_puts_the_floor_where_jrdbs_base_frame_has_it() -> None:
    # a level sensor 1.8 m above the floor sees the floor at z = -1.8 in its own frame
    floor = np.array([[2.0, 0.0, -1.8, 1.0], [0.0, 5.0, -1.8, 1.0]], dtype=np.float32)
    base = to_base_frame(floor, base_T_sensor_from(base_height_m=1.8))
    np.testing.assert_allclose(base[:, 2], -NOMINAL_BASE_HEIGHT_M, atol=1e-6)
    np.testing.assert_array_equal(base[:, :2], floor[:, :2])
    assert to_base_frame(floor, base_T_sensor_from()) is floor  # no pose: already in base


def test_a_matrix_is_applied_and_checked(tmp_path: Path) -> None:
    yaw = np.eye(4)
    yaw[:2, :2] = [[0.0, -1.0], [1.0, 0.0]]  # 90° about z
    yaw[:3, 3] = [0.1, 0.0, 0.3]
    text = ",".join(str(v) for v in yaw.ravel())
    np.testing.assert_array_equal(read_matrix(text), yaw)
    np.savetxt(tmp_path / "m.txt", yaw)
    np.testing.assert_array_equal(read_matrix(str(tmp_path / "m.txt")), yaw)
    base = to_base_frame(POINTS[:1].astype(np.float32), base_T_sensor_from(matrix=yaw))
    np.testing.assert_allclose(base[0], [0.1 - 2.0, 1.0, 0.8, 7.0], atol=1e-6)
    with pytest.raises(DataError, match="rigid transform"):
        base_T_sensor_from(matrix=2.0 * np.eye(4))
    with pytest.raises(DataError, match="expected 16 numbers"):
        read_matrix("1,2,3")
    with pytest.raises(DataError, match="not both"):
        base_T_sensor_from(1.0, np.eye(4))


@pytest.fixture
def packaged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, make_config: Callable[..., EgoNeMoConfig]
) -> Path:
    """A tiny model registered as the default packaged one, in a folder of its own."""
    cfg = make_config("motion-gs-freq-pni")
    folder = tmp_path / "pretrained"
    folder.mkdir()
    path = folder / "tiny.pt"
    save_checkpoint(path, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    monkeypatch.setattr(pretrained, "pretrained_dir", lambda: folder)
    entry = pretrained.PretrainedModel("tiny.pt", digest, "a tiny test model")
    monkeypatch.setattr(pretrained, "PRETRAINED", {pretrained.DEFAULT: entry, "other": entry})
    return path


def test_the_packaged_model_loads_after_its_hash_is_checked(packaged: Path) -> None:
    est = MoDEstimator.pretrained(device="cpu")
    assert est.config.name == "motion-gs-freq-pni"
    assert pretrained.resolve_checkpoint("pretrained:other") == packaged
    assert pretrained.resolve_checkpoint(None) == packaged
    assert pretrained.resolve_checkpoint("runs/x.ckpt") == Path("runs/x.ckpt")
    with pytest.raises(CheckpointError, match="no pretrained model named 'nope'"):
        MoDEstimator.pretrained("nope")


def test_a_damaged_or_missing_packaged_file_is_refused(packaged: Path) -> None:
    data = bytearray(packaged.read_bytes())
    data[len(data) // 2] ^= 0xFF
    packaged.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="damaged or was replaced; reinstall"):
        MoDEstimator.pretrained(device="cpu")
    packaged.unlink()
    with pytest.raises(CheckpointError, match="are missing from the installed package"):
        MoDEstimator.pretrained(device="cpu")


def test_estimate_without_checkpoint_uses_the_packaged_model_and_says_so(
    packaged: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = np.random.default_rng(0)
    sensor = (rng.uniform(-1, 1, (2000, 4)) * [8, 8, 1, 100]).astype(np.float32)
    sensor[:, 2] -= 1.2  # a sensor 1.5 m up: most returns below it
    sensor.tofile(tmp_path / "scan.bin")
    out = tmp_path / "mod.csv"
    args = ["estimate", "--scan", str(tmp_path / "scan.bin"), "--base-height", "1.5"]
    assert main([*args, "--out", str(out), "--device", "cpu", "--set", "step_m=2.0"]) == 0
    assert "using the pretrained model egonemo-synth" in capsys.readouterr().out
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    field = MoDEstimator.from_checkpoint(packaged).estimate(
        to_base_frame(sensor, base_T_sensor_from(1.5))
    )
    xy = rows[::3, :2]
    np.testing.assert_allclose(rows[::3, 10], field.frequency(xy), atol=1e-5)
    # the shift matters: the same file read as if already in the base frame differs
    unshifted = MoDEstimator.from_checkpoint(packaged).estimate(sensor)
    assert not np.allclose(unshifted.frequency(xy), field.frequency(xy), atol=1e-5)


def test_plot_motion_map_of_a_user_scan_without_checkpoint(
    packaged: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = np.random.default_rng(1)
    np.save(tmp_path / "scan.npy", rng.uniform(-6, 6, (1500, 3)))
    out = tmp_path / "map.png"
    args = ["plot", "motion-map", "--scan", str(tmp_path / "scan.npy"), "--out", str(out)]
    assert main([*args, "--device", "cpu"]) == 0
    assert "using the pretrained model" in capsys.readouterr().out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_export_weights_writes_the_slim_file_a_packaged_model_is(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make_config: Callable[..., EgoNeMoConfig]
) -> None:
    cfg = make_config("motion-gs-freq-pni")
    model = EgoNeMo(cfg.model)
    source = tmp_path / "run.ckpt"
    save_checkpoint(source, model, cfg, seed=4, step=321, data_manifest_hash="abc")
    out = tmp_path / "slim.pt"
    assert (
        main(["export", "--checkpoint", str(source), "--format", "weights", "--out", str(out)]) == 0
    )
    printed = capsys.readouterr().out
    assert f"sha256 {hashlib.sha256(out.read_bytes()).hexdigest()}" in printed
    assert "step 321" in printed
    est = MoDEstimator.from_checkpoint(out)
    for key, value in model.state_dict().items():
        assert torch.equal(est.model.state_dict()[key], value)


def _corridor(yaw: float, rng: np.random.Generator) -> np.ndarray:
    """A straight 3 m corridor through the sensor along ``yaw``: floor and two walls."""
    n = 20000
    x = np.concatenate([rng.uniform(-10, 10, n), rng.uniform(-10, 10, n)])
    y = np.concatenate([rng.uniform(-1.5, 1.5, n), np.where(rng.random(n) < 0.5, -1.5, 1.5)])
    z = np.concatenate([np.full(n, -NOMINAL_BASE_HEIGHT_M), rng.uniform(-0.74, 1.5, n)])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([c * x - s * y, s * x + c * y, z, np.full(2 * n, 50.0)]).astype(
        np.float32
    )


@pytest.mark.parametrize("name", sorted(pretrained.PRETRAINED))
def test_the_shipped_models_are_intact_small_and_walk_along_a_corridor(name: str) -> None:
    """Each packaged file passes its hash, fits the 20 MB budget (all of them together), and
    reads geometry: in a bare corridor (floor and two walls, simpler than any simulated
    place) at three headings, its modes along the centre line point along the corridor, one
    way or the other."""
    sizes = [pretrained.pretrained_checkpoint(n).stat().st_size for n in pretrained.PRETRAINED]
    assert sum(sizes) <= 20e6
    est = MoDEstimator.pretrained(name, device="cpu")
    assert est.config.model.backbone.output_stride == 2
    rng = np.random.default_rng(0)
    for yaw in (0.0, 0.6, 1.2):
        t = np.linspace(-4.0, 4.0, 9)
        mix = est.estimate(_corridor(yaw, rng)).query(
            np.column_stack([np.cos(yaw) * t, np.sin(yaw) * t])
        )
        arrays = mix.to_numpy()
        off = np.abs(np.angle(np.exp(1j * (arrays.mean_heading_rad - yaw))))
        along = np.minimum(off, np.pi - off) < np.radians(30.0)
        assert ((arrays.weights * along).sum(axis=1) >= 0.8).all(), yaw
