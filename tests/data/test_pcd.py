from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from egonemo.data.pcd import read_pcd
from egonemo.errors import DataError

from .jrdb_fixture import write_pcd

# Structured (compressible) points, so that binary_compressed really stores LZF data.
POINTS = np.array([[1.0, 2.0, 3.0, 10.0]] * 50 + [[-1.5, 0.25, -0.75, 20.0]] * 50, dtype=np.float32)


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_reads_each_encoding(tmp_path: Path, encoding: str) -> None:
    path = tmp_path / "cloud.pcd"
    write_pcd(path, POINTS, encoding)
    assert f"DATA {encoding}".encode() in path.read_bytes()[:300]
    cloud = read_pcd(path)
    np.testing.assert_allclose(cloud.points, POINTS, atol=1e-6)
    assert cloud.num_dropped == 0


def test_fields_by_name_and_intensity_optional(tmp_path: Path) -> None:
    # z before x, extra field, no intensity.
    path = tmp_path / "c.pcd"
    path.write_text(
        "VERSION 0.7\nFIELDS z ring x y\nSIZE 4 2 4 4\nTYPE F U F F\nCOUNT 1 1 1 1\n"
        "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n"
        "3 7 1 2\n-1 8 4 5\n"
    )
    cloud = read_pcd(path)
    np.testing.assert_allclose(cloud.points, [[1, 2, 3, 0], [4, 5, -1, 0]])


def test_non_finite_points_dropped_and_counted(tmp_path: Path) -> None:
    pts = POINTS.copy()
    pts[3, 0] = np.nan
    pts[7, 2] = np.inf
    path = tmp_path / "nan.pcd"
    write_pcd(path, pts, "binary")
    cloud = read_pcd(path)
    assert cloud.num_dropped == 2
    assert len(cloud.points) == len(POINTS) - 2
    assert np.isfinite(cloud.points).all()


@pytest.mark.parametrize("encoding", ["binary", "binary_compressed"])
def test_truncated_file_names_the_file(tmp_path: Path, encoding: str) -> None:
    path = tmp_path / "000042.pcd"
    write_pcd(path, POINTS, encoding)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])
    with pytest.raises(DataError, match=r"000042\.pcd"):
        read_pcd(path)


def test_garbage_and_missing_xyz(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pcd"
    bad.write_bytes(b"\x00\x01not a pcd at all")
    with pytest.raises(DataError, match=r"bad\.pcd"):
        read_pcd(bad)
    noz = tmp_path / "noz.pcd"
    noz.write_text(
        "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n1 2\n"
    )
    with pytest.raises(DataError, match="lacks field"):
        read_pcd(noz)
    with pytest.raises(DataError, match="does not exist"):
        read_pcd(tmp_path / "nope.pcd")


@pytest.mark.parametrize(
    "points",
    [np.zeros((0, 4), np.float32), np.full((5, 4), np.nan, np.float32)],
    ids=["no-points", "all-nan"],
)
def test_cloud_without_a_finite_point_is_an_error(tmp_path: Path, points: np.ndarray) -> None:
    path = tmp_path / "000007.pcd"
    write_pcd(path, points)
    with pytest.raises(DataError, match=r"000007\.pcd holds no (finite )?point"):
        read_pcd(path)


def test_empty_file_and_bad_header_give_one_line(tmp_path: Path) -> None:
    empty = tmp_path / "empty.pcd"
    empty.write_bytes(b"")
    with pytest.raises(DataError, match=r"empty\.pcd is empty \(0 bytes\)") as err:
        read_pcd(empty)
    assert "\n" not in str(err.value)
    header_only = tmp_path / "half.pcd"
    header_only.write_text("VERSION 0.7\nFIELDS x y z\n")
    with pytest.raises(DataError, match=r"half\.pcd .*header lacks SIZE, TYPE, COUNT") as err:
        read_pcd(header_only)
    assert "\n" not in str(err.value) and "pydantic" not in str(err.value)


@pytest.mark.parametrize(
    ("header", "body", "match"),
    [
        ("POINTS 4000000000\nDATA binary_compressed", b"\x0a\0\0\0\xff\xff\xff\xff" + bytes(10),
         "at most"),
        ("POINTS 1000\nDATA binary_compressed", b"\x0a\0\0\0\xc0\x2e\0\0" + bytes(10), "corrupt"),
        ("POINTS 1000\nDATA binary", bytes(100), "truncated"),
    ],
    ids=["claims-terabytes", "lzf-size-beyond-ratio", "binary-short"],
)  # fmt: skip
def test_header_claims_checked_before_reading(
    tmp_path: Path, header: str, body: bytes, match: str
) -> None:
    path = tmp_path / "lies.pcd"
    path.write_bytes(
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
        + header.encode()
        + b"\n"
        + body
    )
    with pytest.raises(DataError, match=rf"lies\.pcd.*{match}"):
        read_pcd(path)


def test_multi_count_coordinate_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "c.pcd"
    path.write_text(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 2 1 1\nWIDTH 1\nHEIGHT 1\n"
        "POINTS 1\nDATA ascii\n1 2 3 4\n"
    )
    with pytest.raises(DataError, match=r"c\.pcd: field x has COUNT 2; expected 1"):
        read_pcd(path)


def test_one_point_ascii_cloud(tmp_path: Path) -> None:
    path = tmp_path / "one.pcd"
    write_pcd(path, POINTS[:1], "ascii")
    np.testing.assert_allclose(read_pcd(path).points, POINTS[:1])
