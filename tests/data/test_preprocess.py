"""Scan records, the cache and ``egonemo preprocess`` on a hand-made JRDB-format dataset."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from egonemo.cli import main
from egonemo.data.cache import Shard, read_manifest
from egonemo.data.jrdb import load_sequence
from egonemo.data.preprocess import PreprocessConfig, preprocess
from egonemo.data.records import RecordConfig, build_scan_records

from .jrdb_fixture import small_dataset as _dataset
from .jrdb_fixture import write_pcd


def test_scan_records_crop_samples_and_maps(tmp_path: Path) -> None:
    fx = _dataset(tmp_path)
    seq = load_sequence(tmp_path, fx.name)
    result = build_scan_records(seq, RecordConfig(scan_every=20, visibility_azimuth_bins=36))
    assert [r.frame_id for r in result.records] == [0, 20, 40, 60]
    r = result.records[1]
    # Robot at (20/15 * 0.5, 0) facing +y: world heading 0 is base heading -π/2 (= 3π/2).
    assert len(r.sample_xy) > 0
    np.testing.assert_allclose(r.sample_heading_rad, 3 * math.pi / 2, atol=1e-5)
    np.testing.assert_allclose(r.sample_speed_mps, 1.0, atol=1e-5)
    # Base y = -(world x - robot x); base x = world y - 0 = 2.
    np.testing.assert_allclose(r.sample_xy[:, 0], 2.0, atol=1e-5)
    assert np.all(np.abs(r.points[:, :2]) < 10) and len(r.points) < 800
    assert r.ground_z_m == pytest.approx(-0.74, abs=0.02)
    # The static far person (61 counts per cell) sets the std; the walker's lane scores less.
    assert 0 < r.frequency.max() < 1.0 and r.frequency.min() == 0.0
    _, ix = np.unravel_index(np.argmax(r.frequency), r.frequency.shape)
    assert -10 + (ix + 0.5) * 0.2 == pytest.approx(2.0, abs=0.4)  # the walker's lane
    assert r.visibility[50, 50] and r.occupancy.sum() > 0
    assert result.num_samples > len(r.sample_xy)  # track 2 is outside every crop


def test_preprocess_cache_rerun_and_change(tmp_path: Path) -> None:
    fx = _dataset(tmp_path / "data")
    _dataset(tmp_path / "data", name="seq-b")
    out = tmp_path / "cache"
    cfg = PreprocessConfig()
    first = preprocess(tmp_path / "data", out, cfg, progress=False)
    assert sorted(first.processed) == ["train_dataset/seq-a", "train_dataset/seq-b"]
    assert first.num_records == 8
    entries = read_manifest(out)
    assert entries["train_dataset/seq-a"].split == "train"
    shard_path = out / str(entries["train_dataset/seq-a"].shard)
    shard = Shard(shard_path)
    assert len(shard) == 4 and isinstance(shard.record(0).points, np.memmap)
    direct = build_scan_records(load_sequence(tmp_path / "data", fx.name), cfg.records)
    np.testing.assert_array_equal(shard.record(2).points, direct.records[2].points)
    np.testing.assert_array_equal(shard.record(2).frequency, direct.records[2].frequency)

    again = preprocess(tmp_path / "data", out, cfg, progress=False)
    assert again.processed == [] and len(again.skipped) == 2

    # Touch one source file: only that sequence is redone.
    labels = tmp_path / "data" / "train_dataset" / "labels" / "labels_3d" / "seq-b.json"
    os.utime(labels, ns=(1, 1))
    third = preprocess(tmp_path / "data", out, cfg, progress=False)
    assert third.processed == ["train_dataset/seq-b"]
    # A different config redoes everything.
    other = PreprocessConfig(records=RecordConfig(scan_every=40))
    fourth = preprocess(tmp_path / "data", out, other, progress=False)
    assert len(fourth.processed) == 2 and fourth.num_records == 4


def test_bad_sequence_is_reported_and_the_rest_processes(tmp_path: Path) -> None:
    _dataset(tmp_path / "data")
    bad = _dataset(tmp_path / "data", name="seq-bad")
    root = tmp_path / "data" / bad.split
    (root / "odometry" / "seq-bad.json").write_text("{not json")
    # A corrupt cloud in the good sequence: that record is skipped with a named warning.
    pcd = root / "pointclouds" / "upper_velodyne" / "seq-a" / "000020.pcd"
    pcd.write_bytes(pcd.read_bytes()[:-30])
    nan_cloud = np.array([[3.0, 1.0, 0.0, 1.0], [np.nan, 0.0, 0.0, 1.0]] * 2, np.float32)
    nan_cloud[2, 3] = np.nan  # a NaN intensity drops its point too
    write_pcd(root / "pointclouds" / "lower_velodyne" / "seq-a" / "000040.pcd", nan_cloud)
    summary = preprocess(tmp_path / "data", tmp_path / "cache", PreprocessConfig(), progress=False)
    assert summary.processed == ["train_dataset/seq-a"]
    entry = read_manifest(tmp_path / "cache")["train_dataset/seq-a"]
    assert entry.num_dropped_points == 3
    assert any("frame 40: dropped 3 non-finite points" in w for w in summary.warnings)
    assert "seq-bad.json" in summary.failed["train_dataset/seq-bad"]
    assert summary.num_records == 3
    assert any("frame 20" in w and "000020.pcd" in w for w in summary.warnings)
    leftovers = [p.name for p in (tmp_path / "cache").rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []


def test_split_from_splits_yaml_and_official_lists(tmp_path: Path) -> None:
    _dataset(tmp_path / "data", name="synthetic-07", split="test_dataset_without_labels")
    _dataset(tmp_path / "data", name="tressider-2019-04-26_0", split="test_dataset")
    (tmp_path / "data" / "splits.yaml").write_text(
        "train: []\ntest_known: []\ntest_unknown: [synthetic-07]\nlocations: {}\n"
    )
    preprocess(tmp_path / "data", tmp_path / "cache", PreprocessConfig(), progress=False)
    entries = read_manifest(tmp_path / "cache")
    assert entries["test_dataset_without_labels/synthetic-07"].split == "test_unknown"
    assert entries["test_dataset/tressider-2019-04-26_0"].split == "test_known"


def test_cli_smoke(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _dataset(tmp_path / "data")
    status = main(
        [
            "preprocess",
            "--data",
            str(tmp_path / "data"),
            "--out",
            str(tmp_path / "cache"),
            "--scan-every",
            "20",
            "--no-progress",
        ]
    )
    text = capsys.readouterr().out
    assert status == 0
    assert "scan_every: 20" in text and "scan records: 4" in text
    manifest = json.loads((tmp_path / "cache" / "manifest.json").read_text())
    assert manifest["config"]["records"]["scan_every"] == 20


def test_missing_labels_file_warns_with_its_name(tmp_path: Path) -> None:
    fx = _dataset(tmp_path / "data")
    (tmp_path / "data" / fx.split / "labels" / "labels_3d" / f"{fx.name}.json").unlink()
    summary = preprocess(tmp_path / "data", tmp_path / "cache", PreprocessConfig(), progress=False)
    assert summary.num_records == 4 and summary.num_samples == 0
    assert any(f"labels_3d/{fx.name}.json missing" in w for w in summary.warnings)


def test_first_part_of_each_sequence(tmp_path: Path) -> None:
    """``source.duration_fraction``: the reduced-data table's "first half" of a sequence."""
    from egonemo.data.preprocess import SourceConfig
    from egonemo.data.sequence import FirstPart

    _dataset(tmp_path / "data")
    seq = load_sequence(tmp_path / "data", "seq-a")
    half = FirstPart(seq, 0.5)  # scans at frames 0, 20, 40, 60 of 61 at 15 Hz: cut at frame 30
    assert half.frame_ids.tolist() == [0, 20]
    assert half.cut_s == pytest.approx(seq.timestamps_s[0] + 2.0)
    assert half.boxes().t_s.max() <= half.cut_s + 1e-9 < seq.boxes().t_s.max()
    assert half.motion_samples()["t_s"].max() <= half.cut_s + 1e-9
    np.testing.assert_array_equal(half.scan(1), seq.scan(1))

    cfg = PreprocessConfig(source=SourceConfig(duration_fraction=0.5))
    summary = preprocess(tmp_path / "data", tmp_path / "cache", cfg, progress=False)
    assert summary.num_records == 2
    assert cfg.output_hash() != PreprocessConfig().output_hash()
    with pytest.raises(ValueError, match="duration_fraction"):
        SourceConfig(duration_fraction=0.0)
