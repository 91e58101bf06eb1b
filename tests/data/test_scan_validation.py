"""The checks of users' scans (egonemo.data.scan_checks, the readers of egonemo.data.user_scan)
and the estimator refusing what the CLI refuses.

Realistic scans come from :func:`lidar_box`: the returns of a spinning LiDAR in a box of a
room (a floor, four walls and a ceiling, or open sky), ordered ring by ring as a driver writes
them, with 1 cm of range noise.
"""

from __future__ import annotations

import math
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import egonemo
from egonemo import MoDEstimator
from egonemo.cli import main
from egonemo.data.scan_checks import (
    NOMINAL_BASE_HEIGHT_M,
    DroppedPointsWarning,
    ScanFrameWarning,
    _Rows,
    _TensorRows,
    check_points,
    check_units,
    frame_advice,
    order_statistics,
    sample_step,
    spreads,
)
from egonemo.data.user_scan import (
    base_T_sensor_from,
    junk_fraction,
    looks_like_xyz_only,
    read_scan,
    to_base_frame,
)
from egonemo.errors import DataError
from egonemo.model.estimator import save_checkpoint
from egonemo.model.network import EgoNeMo
from tests.model.conftest import tiny_config


def lidar_box(
    length_m: float,
    width_m: float,
    height_m: float,
    sensor_height_m: float,
    rings: int = 16,
    azimuths: int = 900,
    fov_deg: tuple[float, float] = (-15.0, 15.0),
    intensity_max: float = 1.0,
    seed: int = 0,
) -> np.ndarray:
    """``(N, 4)`` float32 x, y, z, intensity in the sensor's frame: a level LiDAR
    ``sensor_height_m`` above the floor of a ``length × width × height`` box centred on it
    (``height_m`` inf: no ceiling), its returns within 120 m."""
    rng = np.random.default_rng(seed)
    el = np.radians(np.linspace(*fov_deg, rings))
    az = np.linspace(-np.pi, np.pi, azimuths, endpoint=False)
    e, a = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)
    planes = [(0, length_m / 2), (0, -length_m / 2), (1, width_m / 2), (1, -width_m / 2)]
    planes += [(2, -sensor_height_m), (2, height_m - sensor_height_m)]
    t = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, offset in planes:
            hit = offset / d[:, axis]
            t = np.where((hit > 0) & (hit < t), hit, t)
    t += rng.normal(0.0, 0.01, len(t))
    seen = t < 120.0
    xyz = d[seen] * t[seen, None]
    return np.column_stack([xyz, rng.uniform(0, intensity_max, len(xyz))]).astype(np.float32)


SCENES = {
    # name: (length, width, height, sensor height, rings, azimuths, field of view)
    "corridor": (20.0, 3.0, 2.5, 0.74, 16, 900, (-15.0, 15.0)),
    "room": (4.0, 4.0, 2.5, 0.74, 16, 900, (-15.0, 15.0)),
    "hall": (60.0, 40.0, 8.0, 1.0, 16, 900, (-15.0, 15.0)),
    "street": (240.0, 16.0, math.inf, 1.73, 64, 1000, (-24.8, 2.0)),  # KITTI-like
}


def scene(name: str, intensity_max: float = 1.0) -> tuple[np.ndarray, float]:
    """A scene's scan in its sensor's frame and the sensor's height above the floor."""
    length, width, height, sensor_h, rings, azimuths, fov = SCENES[name]
    cloud = lidar_box(length, width, height, sensor_h, rings, azimuths, fov, intensity_max)
    return cloud, sensor_h


def base_scan(name: str = "corridor") -> np.ndarray:
    """A scene's scan in the base frame (its floor at -0.74 m)."""
    cloud, sensor_h = scene(name)
    return to_base_frame(cloud, base_T_sensor_from(sensor_h))


def caught(category: type[Warning], call: object) -> list[Warning]:
    """The warnings of ``category`` that ``call()`` issues."""
    assert callable(call)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        call()
    return [w.message for w in seen if isinstance(w.message, category)]


# --- statistics, worked by hand ---


def test_spreads_and_order_statistics_by_hand() -> None:
    # Four points 2 m from (5, -3) and one on it: the medians of x and y are 5 and -3, the
    # distances 2, 2, 2, 2, 0, their median 2. z's ranks: round(0.1 * 4) = 0 -> 0 and
    # round(0.9 * 4) = 4 -> 10, a height spread of 10.
    xyz = np.array([[7, -3, 0], [3, -3, 1], [5, -1, 2], [5, -5, 3], [5, -3, 10]], dtype=float)
    assert spreads(xyz) == (2.0, 10.0)
    np.testing.assert_array_equal(
        order_statistics(np.array([5.0, 1, 4, 2, 3]), (0.0, 0.5, 1.0)), [1, 3, 5]
    )


@pytest.mark.parametrize(
    ("spread", "height", "unit"),
    [
        (5.2, 1.8, None),  # a corridor in metres
        (60.0, 25.0, None),  # an open square with buildings, still metres
        # sqrt(520 / 8 * 180 / 2) = 76 -> 10^1.9, nearer 100 than 1000
        (520.0, 180.0, "centimetres: divide its x, y, z by 100"),
        # sqrt(5200 / 8 * 1800 / 2) = 765 -> 10^2.9, nearer 1000
        (5200.0, 1800.0, "millimetres: divide its x, y, z by 1000"),
        (200.0, 0.0, "centimetres"),  # planar: the horizontal spread alone, 25 -> 100
        (2.0, 74.0, "centimetres"),  # a floor 74 below, whatever the horizontal spread says
    ],
)
def test_units_are_judged_by_both_spreads(spread: float, height: float, unit: str | None) -> None:
    if unit is None:
        check_units(spread, height, "scan")
    else:
        with pytest.raises(DataError, match=f"scan looks like {unit}"):
            check_units(spread, height, "scan")


def test_frame_advice_names_the_height_or_the_translation() -> None:
    assert frame_advice(-0.74) is None
    assert frame_advice(-0.5) is None  # 0.24 m off: another robot's base, within tolerance
    assert frame_advice(-1.0) is None
    sensor = frame_advice(-1.73)  # a KITTI sensor's frame: 1.73 m above the road
    assert sensor is not None
    assert "the floor is at z = -1.73 m, expected about -0.74 m" in sensor
    assert "--base-height H" in sensor and "H ≈ 1.73 m" in sensor and "by +0.99 m" in sensor
    floor = frame_advice(0.0)  # a frame on the floor
    assert floor is not None
    assert "the floor is at z = 0.00 m" in floor and "z translation is -0.74 m" in floor


def test_junk_is_what_no_lidar_measures() -> None:
    # finite values 1e7, 1.0, 1e-12 and 0: two of the four are junk (0 is a value, NaN is not)
    assert junk_fraction(np.array([1e7, 1.0, 1e-12, 0.0, np.nan])) == 0.5
    assert junk_fraction(np.array([np.nan])) == 0.0


def test_xyz_only_rows_read_four_at_a_time_are_recognised() -> None:
    cloud, _ = scene("corridor")
    xyz = cloud[: len(cloud) // 4 * 4, :3]
    assert looks_like_xyz_only(xyz.reshape(-1, 4))  # the same values, 4 to a row
    assert not looks_like_xyz_only(cloud)
    signed = cloud.copy()
    signed[:, 3] = np.random.default_rng(0).uniform(-100, 100, len(cloud))
    assert not looks_like_xyz_only(signed)  # negative, but not spread like the coordinates


# --- shapes and types ---


@pytest.mark.parametrize("columns", [3, 4])
def test_a_transposed_array_is_refused_as_transposed(tmp_path: Path, columns: int) -> None:
    points = base_scan()[:, :columns].T  # (3|4, N)
    with pytest.raises(DataError, match=rf"points: a \({columns}, \d+\) array looks transposed"):
        check_points(points)
    np.save(tmp_path / "t.npy", points)
    with pytest.raises(DataError, match=r"t\.npy: a .* array looks transposed.*pass points\.T"):
        read_scan(tmp_path / "t.npy")
    check_points(points.T)  # the right way round it passes


def test_few_points_with_four_values_are_not_taken_for_transposed() -> None:
    assert check_points(np.eye(4) + 1.0).num_rows == 4  # (4, 4): 4 points of x, y, z, i
    with pytest.raises(DataError, match=r"expected an \(N, 3\) or \(N, 4\) array"):
        check_points(np.ones((10, 5)))
    with pytest.raises(DataError, match=r"expected an \(N, 3\) or \(N, 4\) array"):
        check_points(np.ones(12))


def test_empty_scans_are_refused(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"points holds no points \(an empty \(0, 3\) array\)"):
        check_points(np.zeros((0, 3)))
    np.save(tmp_path / "e.npy", np.zeros((0, 4), np.float32))
    with pytest.raises(DataError, match=r"e\.npy holds no points"):
        read_scan(tmp_path / "e.npy")
    (tmp_path / "e.bin").write_bytes(b"")
    with pytest.raises(DataError, match=r"e\.bin holds no points"):
        read_scan(tmp_path / "e.bin")


def test_integers_are_read_as_floats_and_bools_refused() -> None:
    base = base_scan()
    millimetres = np.round(base[:, :3] * 1000).astype(np.int32)  # how some drivers write them
    with pytest.raises(DataError, match="looks like millimetres: divide its x, y, z by 1000"):
        check_points(millimetres)
    metres = np.array([[1, 2, 0], [3, -4, 1], [-5, 0, 0]], dtype=np.int64)
    assert check_points(metres).num_rows == 3
    with pytest.raises(DataError, match="dtype kind 'b'"):
        check_points(np.ones((5, 3), dtype=bool))
    with pytest.raises(DataError, match="dtype kind 'c'"):
        check_points(np.ones((5, 3), dtype=complex))
    with pytest.raises(DataError, match="dtype kind 'b'"):
        check_points(torch.ones(5, 3, dtype=torch.bool))


def test_tensors_and_read_only_memory_maps_give_the_arrays_summary(tmp_path: Path) -> None:
    points = base_scan()
    points[:7, :3] = 0.0  # no-return rows
    points[7:9, 1] = np.nan
    np.save(tmp_path / "p.npy", points)
    memmap = np.load(tmp_path / "p.npy", mmap_mode="r")
    assert not memmap.flags.writeable
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DroppedPointsWarning)
        summaries = {check_points(p) for p in (points, memmap, torch.from_numpy(points))}
    assert len(summaries) == 1
    (summary,) = summaries
    assert (summary.num_rows, summary.num_no_return, summary.num_non_finite) == (
        len(points),
        7,
        2,
    )
    assert summary.floor_z_m == pytest.approx(-0.74, abs=0.02)


def test_a_tensor_off_the_cpu_is_counted_and_sampled_as_an_array_is() -> None:
    # The device path (torch ops where the tensor lies), run here on a CPU tensor.
    points = base_scan("hall")[:, :3].copy()
    points[::50] = 0.0
    points[1::97, 2] = np.nan
    on_device, as_array = _TensorRows(torch.from_numpy(points)), _Rows(points)
    for name in ("num_rows", "num_non_finite", "num_zero", "num_valid"):
        assert getattr(on_device, name) == getattr(as_array, name), name
    np.testing.assert_array_equal(on_device.valid.numpy(), as_array.valid)
    np.testing.assert_array_equal(
        on_device.sample(on_device.valid, on_device.num_valid),
        as_array.sample(as_array.valid, as_array.num_valid),
    )
    np.testing.assert_array_equal(on_device.sample_in_crop(), as_array.sample_in_crop())
    np.testing.assert_array_equal(on_device.valid_xy_bounds(), as_array.valid_xy_bounds())


def test_the_sample_stride_is_prime_to_the_periods_of_lasers_and_columns() -> None:
    assert [sample_step(n) for n in (10, 2048, 2049, 6 * 2048, 32 * 2048)] == [1, 1, 7, 7, 37]
    # 2049 rows need a stride of 2 -> 7 (2, 3, 4, 5, 6 share a factor with 30), 32 -> 37


# --- KITTI .bin: what the bytes say ---


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("intensity_max", [1.0, 255.0])
def test_genuine_kitti_scans_read_without_a_complaint(
    tmp_path: Path, name: str, intensity_max: float
) -> None:
    cloud, sensor_h = scene(name, intensity_max)
    cloud.astype("<f4").tofile(tmp_path / "s.bin")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not a single warning
        got = read_scan(tmp_path / "s.bin", base_height=sensor_h)
        check_points(got)  # its floor where the base frame has it: no ScanFrameWarning
    np.testing.assert_allclose(got, to_base_frame(cloud, base_T_sensor_from(sensor_h)))


@pytest.mark.parametrize(
    ("name", "values"),
    [
        ("float64", lambda c: c.astype(np.float64) + 1e-4),  # computed in double precision
        ("float64-of-float32", lambda c: c.astype(np.float64)),  # float32 values widened
    ],
)
def test_a_float64_bin_is_refused_as_float64(tmp_path: Path, name: str, values: object) -> None:
    cloud, _ = scene("corridor")
    assert callable(values)
    data = values(cloud[:1000])  # 1000 points of 32 bytes: 32000 bytes, a multiple of 16
    data.tofile(tmp_path / "d.bin")
    with pytest.raises(DataError, match=r"d\.bin looks like float64") as err:
        read_scan(tmp_path / "d.bin")
    assert "its 32000 bytes would fit 1000 points of x, y, z, intensity at 32 bytes a point" in (
        str(err.value)
    )
    np.ascontiguousarray(data[:, :3]).tofile(tmp_path / "xyz.bin")  # 24000 bytes
    with pytest.raises(DataError, match=r"or 1000 of x, y, z at 24"):
        read_scan(tmp_path / "xyz.bin")


def test_bytes_that_are_not_floats_at_all_are_refused(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    (tmp_path / "r.bin").write_bytes(rng.integers(0, 256, 16 * 500, dtype=np.uint8).tobytes())
    with pytest.raises(DataError, match=r"which no LiDAR measures: the file is not little-endian"):
        read_scan(tmp_path / "r.bin")


@pytest.mark.parametrize("name", sorted(SCENES))
def test_an_xyz_only_bin_is_refused_as_xyz_only(tmp_path: Path, name: str) -> None:
    cloud, sensor_h = scene(name)
    xyz = cloud[: len(cloud) // 4 * 4, :3]  # 12 bytes a point, 4k points: divisible by 16
    xyz.astype("<f4").tofile(tmp_path / "xyz.bin")
    with pytest.raises(DataError, match=r"looks like float32 x, y, z without intensity"):
        read_scan(tmp_path / "xyz.bin", base_height=sensor_h)
    xyz[:-1].astype("<f4").tofile(tmp_path / "odd.bin")  # 4k - 1 points: not divisible
    with pytest.raises(DataError, match=r"not a whole number of KITTI points.*12 bytes"):
        read_scan(tmp_path / "odd.bin")


# --- units ---


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize(
    ("factor", "unit"), [(100, "centimetres"), (1000, "millimetres")], ids=["cm", "mm"]
)
def test_centimetres_and_millimetres_are_refused_with_the_factor(
    tmp_path: Path, name: str, factor: int, unit: str
) -> None:
    points = base_scan(name)
    check_points(points, warn=False)  # in metres it passes
    scaled = points.copy()
    scaled[:, :3] *= factor
    np.save(tmp_path / "s.npy", scaled)
    message = rf"s\.npy looks like {unit}: divide its x, y, z by {factor}"
    with pytest.raises(DataError, match=message):
        read_scan(tmp_path / "s.npy")


def test_far_returns_do_not_make_a_metre_scan_look_like_centimetres() -> None:
    points = base_scan("corridor")
    rng = np.random.default_rng(1)
    far = len(points) // 20  # 5 % of returns from 100 to 120 m away, up to 20 m high
    a = rng.uniform(-np.pi, np.pi, far)
    r = rng.uniform(100, 120, far)
    points[:far, :3] = np.column_stack([r * np.cos(a), r * np.sin(a), rng.uniform(-0.7, 20, far)])
    summary = check_points(points, warn=False)
    assert summary.spread_m < 5.0 and summary.height_spread_m < 4.0


def test_a_metre_scan_far_from_the_origin_is_refused_for_its_frame_not_its_units() -> None:
    points = base_scan("corridor")
    points[:, :2] += [500.0, 300.0]  # a map frame
    with pytest.raises(DataError, match=r"points: none of its \d+ points lies in the crop"):
        check_points(points)


# --- no-return rows ---


def test_no_return_rows_are_dropped_and_counted(tmp_path: Path) -> None:
    points = base_scan()
    n = len(points)
    rows = np.concatenate([points, np.zeros((500, 4), np.float32)])
    rows[[3, 30, 300], 2] = [np.nan, np.inf, -np.inf]
    rows[n:, 3] = 7.0  # a no-return row is (0, 0, 0) whatever its intensity
    np.save(tmp_path / "z.npy", rows)
    with pytest.warns(DroppedPointsWarning) as record:
        got = read_scan(tmp_path / "z.npy")
    (warning,) = [w.message for w in record]
    assert isinstance(warning, DroppedPointsWarning)
    assert (warning.num_no_return, warning.num_non_finite, warning.num_rows) == (500, 3, n + 500)
    assert f"dropped 500 no-return points (0, 0, 0) and 3 non-finite points of its {n + 500}" in (
        str(warning)
    )
    np.testing.assert_array_equal(got, np.delete(points, [3, 30, 300], axis=0))
    copied = pickle.loads(pickle.dumps(warning))  # raised in a worker, it crosses whole
    assert (str(copied), copied.num_no_return, copied.num_non_finite) == (str(warning), 500, 3)
    # Given to the estimator's check as they are, they are counted and warned about
    (kept,) = caught(DroppedPointsWarning, lambda: check_points(rows))
    assert "500 of its" in str(kept) and "(0, 0, 0)" in str(kept)


def test_a_scan_of_no_returns_is_refused(tmp_path: Path) -> None:
    rows = np.zeros((40, 4), np.float32)
    rows[:4, 0] = np.nan
    np.save(tmp_path / "n.npy", rows)
    with pytest.raises(DataError, match=r"n\.npy holds no return: of its 40 rows, 36 are"):
        read_scan(tmp_path / "n.npy")
    with pytest.raises(DataError, match=r"points holds no return: of its 40 rows, 36 are"):
        check_points(rows)


# --- the frame ---


@pytest.mark.parametrize("name", sorted(SCENES))
def test_a_scan_in_the_base_frame_gets_no_frame_warning(name: str) -> None:
    assert caught(ScanFrameWarning, lambda: check_points(base_scan(name))) == []


def test_the_floor_is_found_where_the_scan_sees_it() -> None:
    # The corridor's lowest ring (-15°) meets the floor 0.74 / tan 15° = 2.8 m away; the 4 m
    # room's walls come first, so its lowest returns are on the walls, 2 tan 15° = 0.54 m below
    # the sensor (-0.54 m in the base frame): still within the tolerance.
    assert check_points(base_scan("corridor")).floor_z_m == pytest.approx(-0.74, abs=0.02)
    assert check_points(base_scan("room")).floor_z_m == pytest.approx(-0.54, abs=0.03)


def test_a_scan_with_its_floor_at_zero_gets_a_frame_warning() -> None:
    points = base_scan("corridor")
    points[:, 2] += NOMINAL_BASE_HEIGHT_M  # the floor at z = 0
    (warning,) = caught(ScanFrameWarning, lambda: check_points(points))
    assert "points: the floor is at z = 0.00 m, expected about -0.74 m" in str(warning)
    assert "z translation is -0.74 m" in str(warning)


def test_a_sensor_frame_scan_gets_the_height_to_give(tmp_path: Path) -> None:
    cloud, _ = scene("street")  # the road 1.73 m below the sensor
    cloud.tofile(tmp_path / "k.bin")
    (warning,) = caught(ScanFrameWarning, lambda: check_points(read_scan(tmp_path / "k.bin")))
    assert "the floor is at z = -1.73 m" in str(warning) and "H ≈ 1.73 m" in str(warning)
    fixed = read_scan(tmp_path / "k.bin", base_height=1.73)
    assert caught(ScanFrameWarning, lambda: check_points(fixed)) == []


def test_a_base_transform_as_array_text_or_file_is_the_base_height(tmp_path: Path) -> None:
    cloud, sensor_h = scene("room")
    np.save(tmp_path / "s.npy", cloud)
    pose = np.eye(4)
    pose[2, 3] = sensor_h - NOMINAL_BASE_HEIGHT_M  # a level sensor 0.74 m up: no shift at all
    pose[:2, :2] = [[0.0, -1.0], [1.0, 0.0]]  # and turned 90° about z
    np.savetxt(tmp_path / "pose.txt", pose)
    text = ",".join(f"{v:g}" for v in pose.ravel())
    got = [
        read_scan(tmp_path / "s.npy", base_transform=form)
        for form in (pose, text, str(tmp_path / "pose.txt"), tmp_path / "pose.txt")
    ]
    for other in got[1:]:
        np.testing.assert_array_equal(other, got[0])
    np.testing.assert_allclose(got[0][:, 0], -cloud[:, 1], atol=1e-6)
    with pytest.raises(DataError, match="not both"):
        read_scan(tmp_path / "s.npy", base_height=1.0, base_transform=pose)


def test_read_scan_is_public() -> None:
    assert egonemo.read_scan is read_scan
    assert egonemo.ScanFrameWarning is ScanFrameWarning


# --- the estimator refuses what the CLI refuses ---


@pytest.fixture(scope="module")
def estimator() -> MoDEstimator:
    cfg = tiny_config("motion-gs-freq-pni")
    return MoDEstimator.from_model(EgoNeMo(cfg.model), cfg, device="cpu")


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((0, 4), np.float32), r"points holds no points"),
        (base_scan().T, r"points: a \(4, \d+\) array looks transposed"),
        (base_scan() * [1000, 1000, 1000, 1], "points looks like millimetres"),
        (
            base_scan() + np.array([500, 0, 0, 0]),
            r"points: none of its \d+ points lies in the crop",
        ),
    ],
    ids=["empty", "transposed", "millimetres", "outside-the-crop"],
)
def test_the_estimator_refuses_what_read_scan_refuses(
    estimator: MoDEstimator, points: np.ndarray, message: str
) -> None:
    with pytest.raises(DataError, match=message):
        estimator.estimate(points)
    with pytest.raises(DataError, match=message.replace("points", r"scans\[1\]", 1)):
        estimator.estimate_batch([base_scan(), points])
    with pytest.raises(DataError, match=message):
        estimator.estimate(torch.from_numpy(np.ascontiguousarray(points, dtype=np.float32)))


def test_the_estimator_warns_on_the_frame_and_reads_memory_maps(
    estimator: MoDEstimator, tmp_path: Path
) -> None:
    points = base_scan()
    assert caught(ScanFrameWarning, lambda: estimator.estimate(points)) == []
    lifted = points + np.array([0.0, 0.0, NOMINAL_BASE_HEIGHT_M, 0.0])
    (warning,) = caught(ScanFrameWarning, lambda: estimator.estimate(lifted))
    assert "the floor is at z = 0.00 m" in str(warning)
    np.save(tmp_path / "p.npy", points)
    record = np.load(tmp_path / "p.npy", mmap_mode="r")  # as the training cache holds them
    xy = np.array([[1.0, 0.5], [-3.0, 2.0]])
    np.testing.assert_allclose(
        estimator.estimate(record).frequency(xy), estimator.estimate(points).frequency(xy)
    )


def test_the_cli_refuses_a_millimetre_scan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tiny_config("motion-gs-freq-pni")
    ckpt = tmp_path / "m.ckpt"
    save_checkpoint(ckpt, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    cloud, sensor_h = scene("corridor")
    np.save(tmp_path / "mm.npy", cloud * [1000, 1000, 1000, 1])
    out = tmp_path / "mod.csv"
    args = ["estimate", "--checkpoint", str(ckpt), "--scan", str(tmp_path / "mm.npy")]
    assert main([*args, "--base-height", f"{sensor_h}", "--out", str(out), "--device", "cpu"]) == 2
    assert "mm.npy looks like millimetres: divide its x, y, z by 1000" in capsys.readouterr().err
    assert not out.exists()
