"""``egonemo predict --tracks``: the CSV reader names the line and column of a bad value."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from egonemo.commands.predict import read_tracks_csv
from egonemo.errors import DataError


def test_tracks_csv_reads_columns(tmp_path: Path) -> None:
    path = tmp_path / "tracks.csv"
    path.write_text("t_s,track_id,x,y\n0.0,1,2.5,-1.0\n0.4,1,2.9,-1.0\n")
    t_s, track_id, x, y = read_tracks_csv(path)
    np.testing.assert_allclose(t_s, [0.0, 0.4])
    np.testing.assert_array_equal(track_id, [1, 1])
    np.testing.assert_allclose(x, [2.5, 2.9])
    np.testing.assert_allclose(y, [-1.0, -1.0])


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("0.0,1,2.5,-1.0\n0.4,1,nan,-1.0\n", "column x .* on line 3"),
        ("0.0,1,2.5,-1.0\n0.4,1,2.9,\n", "column y .* on line 3"),
        ("inf,1,2.5,-1.0\n", "column t_s .* on line 2"),
        ("", "no rows"),
    ],
)
def test_a_bad_value_is_named(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "tracks.csv"
    path.write_text("t_s,track_id,x,y\n" + body)
    with pytest.raises(DataError, match=message):
        read_tracks_csv(path)
