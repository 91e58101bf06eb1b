"""Sensor rigs: what each writes, and that the readers get its cloud back in the base frame."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from egonemo.config import ConfigError, load_config
from egonemo.jrdb_format import JRDB_CALIBRATION, LIDARS
from egonemo.sim.lidar import LidarConfig, LidarScan, jrdb_sensors
from egonemo.sim.sensors import RIGS, SensorConfig, draw_rig, jrdb_files

UPPER_Z = float(JRDB_CALIBRATION["upper_velodyne"].base_T_lidar()[2, 3])


def test_default_is_jrdb_rig_and_draws_nothing() -> None:
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    rig = draw_rig(SensorConfig(), LidarConfig(), rng)
    assert rig.jrdb and rig.description == "jrdb"
    assert rng.bit_generator.state == state
    for (lidar, pose), name in zip(rig.sensors, LIDARS, strict=True):
        assert lidar == LidarConfig()
        np.testing.assert_array_equal(pose, JRDB_CALIBRATION[name].base_T_lidar())


@pytest.mark.parametrize(
    ("name", "beams", "firings"),
    [("vlp16", 16, 1808), ("hdl32", 32, 2250), ("os1-64", 64, 1024), ("jrdb", 16, 1206)],
)
def test_named_rigs_follow_their_datasheets(name: str, beams: int, firings: int) -> None:
    cfg = SensorConfig(rigs=(name,), height_offset_range_m=(0.25, 0.25))
    rig = draw_rig(cfg, LidarConfig(), np.random.default_rng(0))
    assert not rig.jrdb and rig.description.startswith(f"{name} height+0.25m")
    for lidar, _pose in rig.sensors:
        assert len(lidar.elevations_deg) == beams
        assert lidar.azimuths_rad.size == firings
    # one sensor at JRDB's upper position (JRDB's rig: both), lifted by the offset
    expected_z = sorted(
        float(JRDB_CALIBRATION[n].base_T_lidar()[2, 3]) + 0.25
        for n in (LIDARS if name == "jrdb" else LIDARS[:1])
    )
    assert sorted(float(p[2, 3]) for _, p in rig.sensors) == pytest.approx(expected_z)


def test_hdl32_spans_its_vertical_field_of_view() -> None:
    rig = draw_rig(SensorConfig(rigs=("hdl32",)), LidarConfig(), np.random.default_rng(0))
    el = rig.sensors[0].lidar.elevations_deg
    assert el[0] == pytest.approx(-30.67) and el[-1] == pytest.approx(10.67)
    assert np.diff(el) == pytest.approx(np.full(31, 41.34 / 31))


def test_drawn_settings_stay_in_their_ranges() -> None:
    cfg = SensorConfig(
        rigs=RIGS,
        height_offset_range_m=(-0.3, 0.5),
        azimuth_step_scale_range=(0.75, 2.0),
        dropout_range=(0.0, 0.1),
    )
    rng = np.random.default_rng(1)
    drawn = {draw_rig(cfg, LidarConfig(), rng).description.split()[0] for _ in range(60)}
    assert drawn == set(RIGS)
    for _ in range(20):
        rig = draw_rig(cfg, LidarConfig(), rng)
        for lidar, _pose in rig.sensors:
            assert 0.0 <= lidar.dropout_prob <= 0.1


def test_config_refuses_unknown_rig_and_bad_ranges() -> None:
    with pytest.raises(ConfigError, match="'hdl64' is unknown"):
        SensorConfig(rigs=("hdl64",))
    with pytest.raises(ConfigError, match="height_offset_range_m"):
        SensorConfig(height_offset_range_m=(0.5, 0.1))
    with pytest.raises(ConfigError, match="tilt_std_deg"):
        SensorConfig(tilt_std_deg=-1.0)


def test_jrdb_files_alternate_and_merge_back_to_the_base_frame() -> None:
    rng = np.random.default_rng(2)
    cfg = SensorConfig(rigs=("hdl32",), height_offset_range_m=(0.4, 0.4), tilt_std_deg=3.0)
    rig = draw_rig(cfg, LidarConfig(), rng)
    pts = np.column_stack([rng.uniform(-8, 8, (101, 3)), rng.uniform(0, 255, 101)])
    scans = [LidarScan(pts.astype(np.float32), np.full(101, -1))]
    files = jrdb_files(rig, scans)
    assert [len(files[n]) for n in LIDARS] == [51, 50]
    merged = np.empty((101, 4))
    for k, name in enumerate(LIDARS):
        pose = JRDB_CALIBRATION[name].base_T_lidar()
        merged[k::2, :3] = files[name][:, :3] @ pose[:3, :3].T + pose[:3, 3]
        merged[k::2, 3] = files[name][:, 3]
    # the sensor sits at the upper position, 0.4 m higher, and the cloud carries the rig's tilt
    sensor = rig.written_T_base @ rig.sensors[0].base_T_sensor
    want = pts[:, :3] @ sensor[:3, :3].T + sensor[:3, 3]
    np.testing.assert_allclose(merged[:, :3], want, atol=2e-5)
    np.testing.assert_array_equal(merged[:, 3], pts[:, 3].astype(np.float32))
    # the tilt is a rotation (no stretch), by a few degrees
    r = rig.written_T_base[:3, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert 0.0 < math.degrees(math.acos(min(r[2, 2], 1.0))) < 15.0


def test_sensors_of_jrdb_rig_are_the_calibration() -> None:
    for (_, pose), name in zip(jrdb_sensors(LidarConfig()), LIDARS, strict=True):
        np.testing.assert_array_equal(pose, JRDB_CALIBRATION[name].base_T_lidar())


def _simulate(out: Path, *overrides: str) -> None:
    from egonemo.sim.world import SimulateConfig, simulate_dataset

    cfg = load_config(
        SimulateConfig,
        overrides=[
            f"out={out}",
            "locations=1",
            "sequences_per_location=1",
            "duration_s=2.0",
            "lidar_every=15",
            "crowd.warmup_s=1.0",
            *overrides,
        ],
    )
    simulate_dataset(cfg)


def test_a_world_recorded_by_another_rig_reads_back_in_its_beam_pattern(tmp_path: Path) -> None:
    """Every point of an HDL-32E mounted 0.5 m higher lies on one of its 32 beams, seen from
    where it sits in the base frame; the floor stays at −base height; the people are the same."""
    from egonemo.datasets import scan_of_frame
    from egonemo.sim.writer import load_ground_truth

    _simulate(tmp_path / "jrdb")
    _simulate(
        tmp_path / "hdl32", "sensors.rigs=[hdl32]", "sensors.height_offset_range_m=[0.5, 0.5]"
    )
    name = "corridor-00-2026-01-01_0"
    gt, gt_jrdb = (
        load_ground_truth(tmp_path / "hdl32", name),
        load_ground_truth(tmp_path / "jrdb", name),
    )
    assert gt.sensor_rig.startswith("hdl32 height+0.50m") and gt_jrdb.sensor_rig == "jrdb"
    np.testing.assert_array_equal(gt.tracks, gt_jrdb.tracks)
    seq, i = scan_of_frame(tmp_path / "hdl32", name, 0)
    pts = seq.scan(i).astype(float)
    rel = pts[:, :3] - np.array([0.0, 0.0, UPPER_Z + 0.5])
    elevation = np.degrees(np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1])))
    beams = np.linspace(-30.67, 10.67, 32)
    off = np.abs(elevation[:, None] - beams[None, :]).min(axis=1)
    assert off.max() < 0.01  # range noise runs along the beam: the elevation is exact
    assert len(np.unique(np.abs(elevation[:, None] - beams).argmin(axis=1))) >= 20
    floor = pts[(np.hypot(pts[:, 0], pts[:, 1]) < 5.0) & (pts[:, 2] < -0.5), 2]
    assert np.median(floor) == pytest.approx(-gt.base_height_m, abs=0.01)
