"""THÖR/ATC trajectory CSVs and CLiFF-map CSVs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

import egonemo
from egonemo.errors import DataError
from egonemo.field import MoDField

# Two locations: (0, 0) with two components, (2, 0) with one (MATLAB layout, angle first).
CLIFF_ROWS = [
    "0,0,0.5,1.0,0.2,0.0,0.0,0.05,0.7,1,1",
    "0,0,3.5,0.8,0.3,0.0,0.0,0.02,0.3,1,1",
    "2,0,1.0,1.2,0.1,0.0,0.0,0.04,1.0,1,1",
]


def _density(s: float, a: float, mu_s: float, mu_a: float, var_s: float, var_a: float) -> float:
    """Independent reference: Gaussian speed times a heading Gaussian summed over 3 windings."""
    wrapped = sum(norm.pdf(a + 2 * math.pi * k, mu_a, math.sqrt(var_a)) for k in (-1, 0, 1))
    return float(norm.pdf(s, mu_s, math.sqrt(var_s)) * wrapped)


def test_cliff_map_nearest_location_within_radius(tmp_path: Path) -> None:
    path = tmp_path / "cliff.csv"
    path.write_text("\n".join(CLIFF_ROWS) + "\n")
    cliff = egonemo.load_cliff_map(path, radius_m=1.0)
    assert isinstance(cliff, MoDField)
    xy = np.array([[0.3, 0.1], [1.8, 0.4], [5.0, 5.0]])
    np.testing.assert_array_equal(cliff.contains(xy), [True, True, False])
    speed, heading = np.array([1.0, 1.0, 1.0]), np.array([6.0, 1.3, 1.0])
    lp = cliff.log_prob(xy, speed, heading)
    first = 0.7 * _density(1.0, 6.0, 1.0, 0.5, 0.05, 0.2) + 0.3 * _density(
        1.0, 6.0, 0.8, 3.5, 0.02, 0.3
    )
    assert lp[0] == pytest.approx(math.log(first), abs=1e-6)
    assert lp[1] == pytest.approx(math.log(_density(1.0, 1.3, 1.2, 1.0, 0.04, 0.1)), abs=1e-6)
    assert lp[2] == -math.inf
    assert cliff.query(xy).batch_shape == (3,)


def test_cliff_map_nemo_export_layout_matches(tmp_path: Path) -> None:
    matlab = tmp_path / "matlab.csv"
    matlab.write_text("\n".join(CLIFF_ROWS) + "\n")
    nemo = tmp_path / "nemo.csv"
    nemo.write_text(
        "x,y,mean_speed,mean_motion_angle,var_speed,var_motion_angle,coef,weight\n"
        "0,0,1.0,0.5,0.05,0.2,0,0.7\n0,0,0.8,3.5,0.02,0.3,0,0.3\n2,0,1.2,1.0,0.04,0.1,0,1.0\n"
    )
    xy, s, a = np.array([[0.2, 0.0], [2.1, 0.0]]), np.array([0.9, 1.1]), np.array([0.4, 1.2])
    np.testing.assert_allclose(
        egonemo.load_cliff_map(nemo).log_prob(xy, s, a),
        egonemo.load_cliff_map(matlab).log_prob(xy, s, a),
        atol=1e-9,
    )


def test_cliff_map_bad_file(tmp_path: Path) -> None:
    path = tmp_path / "short.csv"
    path.write_text("1,2,3\n")
    with pytest.raises(DataError, match=r"short\.csv"):
        egonemo.load_cliff_map(path)


@pytest.mark.parametrize(("unit", "scale"), [("m", 1.0), ("mm", 1e-3)], ids=["metres", "mm"])
def test_trajectory_csv_units(tmp_path: Path, unit: str, scale: float) -> None:
    path = tmp_path / "thor.csv"
    path.write_text(
        "time,person_id,x,y,speed,motion_angle\n"
        "100.0,7,1500,-250,1200,-1.0\n100.4,7,1980,-250,1200,7.0\n"
    )
    samples = egonemo.load_trajectory_csv(path, unit=unit)
    assert samples["track_id"].tolist() == [7, 7]
    np.testing.assert_allclose(samples["x"], [1500 * scale, 1980 * scale])
    np.testing.assert_allclose(samples["speed_mps"], 1200 * scale)
    np.testing.assert_allclose(samples["heading_rad"], [2 * math.pi - 1.0, 7.0 - 2 * math.pi])


def test_trajectory_csv_atc_raw_layout_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "atc.csv"
    path.write_text("1351651349.2,9100300,41000,-15000,1200,850,2.0,2.1\n")
    samples = egonemo.load_trajectory_csv(path, unit="mm", layout="atc_raw")
    np.testing.assert_allclose([samples["x"][0], samples["y"][0]], [41.0, -15.0])
    np.testing.assert_allclose(samples["speed_mps"], 0.85)
    np.testing.assert_allclose(samples["heading_rad"], 2.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2,3\n")
    with pytest.raises(DataError, match="6 columns"):
        egonemo.load_trajectory_csv(bad, unit="m")
    with pytest.raises(ValueError, match="unit"):
        egonemo.load_trajectory_csv(path, unit="cm")


@pytest.mark.parametrize(
    ("row", "match"),
    [
        ("0,0,0.5,nan,0.2,0.0,0.0,0.05,0.7,1,1", "line 3: ρ is nan"),
        ("0,0,0.5,1.0,inf,0.0,0.0,0.05,0.7,1,1", "line 3: c_θθ is inf"),
        ("0,0,0.5,1.0,0.2,0.0,0.0,0.05,1e999,1,1", "line 3: w is inf"),
    ],
    ids=["nan-speed", "inf-variance", "overflowing-weight"],
)
def test_cliff_non_finite_value_names_file_line_and_column(
    tmp_path: Path, row: str, match: str
) -> None:
    path = tmp_path / "cliff.csv"
    path.write_text(f"{CLIFF_ROWS[0]}\n\n{row}\n")  # a blank line 2: lines are the file's
    with pytest.raises(DataError, match=rf"cliff\.csv {match}; expected a finite number"):
        egonemo.load_cliff_map(path)


def test_cliff_nan_in_ignored_ratio_column_is_fine(tmp_path: Path) -> None:
    path = tmp_path / "cliff.csv"
    path.write_text(CLIFF_ROWS[2].rsplit(",", 2)[0] + ",nan,nan\n")
    assert len(egonemo.load_cliff_map(path)) == 1


def test_cliff_dropped_components_are_counted_with_reasons(tmp_path: Path) -> None:
    path = tmp_path / "cliff.csv"
    rows = [
        *CLIFF_ROWS,
        "0,0,1.0,1.0,0.2,0.5,0.5,0.05,0.4,1,1",  # |c| > sqrt(0.2 * 0.05): not positive-definite
        "5,5,1.0,1.0,0.2,0.0,0.0,0.05,0.0,1,1",  # weight 0: a location left with nothing
        "5,5,1.0,1.0,-0.2,0.0,0.0,0.05,1.0,1,1",  # negative variance
    ]
    path.write_text("\n".join(rows) + "\n")
    with pytest.warns(UserWarning, match="dropped 3 of 6 components") as record:
        cliff = egonemo.load_cliff_map(path)
    message = str(record[0].message)
    assert "1 with a weight <= 0" in message and "1 with a variance <= 0" in message
    assert "1 with a determinant <= 0" in message and "1 locations are left with none" in message
    assert cliff.warnings == [message]
    # The good components at (0, 0) are untouched by the dropped one.
    keep = tmp_path / "keep.csv"
    keep.write_text("\n".join(CLIFF_ROWS) + "\n")
    xy, s, a = np.array([[0.0, 0.0], [5.0, 5.0]]), np.array([1.0, 1.0]), np.array([0.3, 0.3])
    lp = cliff.log_prob(xy, s, a)
    assert lp[0] == pytest.approx(egonemo.load_cliff_map(keep).log_prob(xy[:1], s[:1], a[:1])[0])
    assert lp[1] == -math.inf


def test_cliff_header_only_and_binary_files(tmp_path: Path) -> None:
    path = tmp_path / "nemo.csv"
    path.write_text("x,y,mean_speed,mean_motion_angle,var_speed,var_motion_angle,coef,weight\n")
    with pytest.raises(DataError, match=r"nemo\.csv has no rows"):
        egonemo.load_cliff_map(path)
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DataError, match=r"nemo\.csv is not UTF-8 text"):
        egonemo.load_cliff_map(path)


def test_cliff_log_prob_checks_shapes(tmp_path: Path) -> None:
    path = tmp_path / "cliff.csv"
    path.write_text("\n".join(CLIFF_ROWS) + "\n")
    cliff = egonemo.load_cliff_map(path)
    one = np.zeros((1, 2))
    with pytest.raises(ValueError, match=r"xy \(1, 2\), speed \(3,\), heading \(3,\)"):
        cliff.log_prob(one, np.ones(3), np.zeros(3))  # one position, three velocities
    with pytest.raises(ValueError, match=r"xy \(2, 2\), speed \(3,\), heading \(2,\)"):
        cliff.log_prob(np.zeros((2, 2)), np.ones(3), np.zeros(2))
    assert cliff.log_prob(np.zeros((2, 2)), 1.0, 0.5).shape == (2,)  # scalars broadcast


@pytest.mark.parametrize(
    ("row", "match"),
    [
        ("100.0,7.5,1500,-250,1200,-1.0", "line 2: person_id 7.5 is not an integer"),
        ("100.0,-7,1500,-250,1200,-1.0", "line 2: person_id -7.0 is not an integer"),
        ("100.0,7,nan,-250,1200,-1.0", "line 2: x is nan"),
        ("1e999,7,1500,-250,1200,-1.0", "line 2: time is inf"),
    ],
    ids=["fractional-id", "negative-id", "nan-x", "overflowing-time"],
)
def test_trajectory_csv_bad_values_name_line_and_column(
    tmp_path: Path, row: str, match: str
) -> None:
    path = tmp_path / "thor.csv"
    path.write_text(f"time,person_id,x,y,speed,motion_angle\n{row}\n")
    with pytest.raises(DataError, match=rf"thor\.csv {match}"):
        egonemo.load_trajectory_csv(path, unit="mm")


def test_trajectory_csv_without_rows_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "thor.csv"
    path.write_text("time,person_id,x,y,speed,motion_angle\n")
    with pytest.raises(DataError, match=r"thor\.csv has no rows"):
        egonemo.load_trajectory_csv(path, unit="m")
