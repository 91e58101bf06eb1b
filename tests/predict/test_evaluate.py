"""Evaluation over windows and the ``egonemo predict`` command, on hand-made flows."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

import egonemo
from egonemo.cli import main
from egonemo.geometry import pose_from_xy_yaw
from egonemo.predict import GridField
from egonemo.predict.evaluate import MethodConfig, WindowMap, evaluate, format_table, write_csv
from egonemo.predict.tracks import WindowConfig, make_windows

from .helpers import diag_mixture


def _tracks(heading_rad: float = 0.0, n_tracks: int = 3, seconds: float = 12.0):
    """Straight walkers at 1 m/s along ``heading_rad``, sampled at 7.5 Hz."""
    t = np.arange(0, seconds, 1 / 7.5)
    rows = []
    for i in range(n_tracks):
        start = np.array([-5.0, -3.0 + 3 * i])
        d = np.array([math.cos(heading_rad), math.sin(heading_rad)])
        xy = start + t[:, None] * d
        rows.append(np.column_stack([t, np.full_like(t, i), xy]))
    table = np.concatenate(rows)
    return table[:, 0], table[:, 1].astype(int), table[:, 2], table[:, 3]


def _east_field(half_extent_m: float = 100.0) -> GridField:
    return GridField.uniform(diag_mixture([1.0], [1.0], [0.0], 0.2, 1e-6), half_extent_m)


CFG = WindowConfig(future_steps=12, stride_steps=6)


@pytest.mark.parametrize("method", ["hmp", "cvm", "cliff-lhmp"])
def test_walkers_along_the_flow_are_predicted_exactly(method):
    windows, counts = make_windows(*_tracks(), CFG)
    result = evaluate(windows, lambda _t: _east_field(), method, [6, 12], 1 / 3)
    assert counts.windows == result.counts.windows > 0
    np.testing.assert_allclose(result.summary.ade_min, 0.0, atol=1e-6)
    np.testing.assert_allclose(result.summary.fde_mean, 0.0, atol=1e-6)
    assert result.counts.start_outside == result.counts.future_leaves_support == 0


def test_rigid_map_frame_changes_nothing_and_support_is_counted():
    tracks = _tracks(heading_rad=0.5)
    windows, _ = make_windows(*tracks, CFG)
    # The same flow expressed in a map frame rotated by -0.5 rad: east there is 0.5 rad here.
    map_T_tracks = pose_from_xy_yaw(2.0, -1.0, -0.5)
    same = evaluate(windows, lambda _t: _flow(0.5), "hmp", [6, 12], 1 / 3)
    moved = evaluate(
        windows, lambda _t: WindowMap(_east_field(), map_T_tracks), "hmp", [6, 12], 1 / 3
    )
    np.testing.assert_allclose(moved.summary.ade_min, same.summary.ade_min, atol=1e-9)
    small = evaluate(windows, lambda _t: _flow(0.5, 4.0), "hmp", [6, 12], 1 / 3)
    assert small.counts.start_outside > 0 and small.counts.future_leaves_support > 0
    assert 0 < small.counts.fallback_fraction < 1


def _flow(heading_rad: float, half_extent_m: float = 100.0) -> GridField:
    mix = diag_mixture([1.0], [1.0], [heading_rad], 0.2, 1e-6)
    return GridField.uniform(mix, half_extent_m)


def test_table_and_csv(tmp_path):
    windows, _ = make_windows(*_tracks(), CFG)
    results = [
        evaluate(windows, lambda _t: _east_field(), m, [6, 12], 1 / 3, MethodConfig(k=2))
        for m in ("hmp", "cvm")
    ]
    text = format_table(results)
    assert "hmp" in text and "cvm" in text and "T=12" in text
    write_csv(tmp_path / "r.csv", results)
    rows = list(csv.DictReader((tmp_path / "r.csv").open()))
    assert [(r["method"], r["horizon"]) for r in rows] == [
        ("hmp", "6"),
        ("hmp", "12"),
        ("cvm", "6"),
        ("cvm", "12"),
    ]
    assert float(rows[0]["ade_min_m"]) == pytest.approx(0.0, abs=1e-6)


def test_predict_command_on_a_cliff_map_and_tracks(tmp_path, monkeypatch, capsys):
    t, ids, x, y = _tracks()
    tracks = tmp_path / "tracks.csv"
    np.savetxt(
        tracks,
        np.column_stack([t, ids, x, y]),
        delimiter=",",
        header="t_s,track_id,x,y",
        comments="",
    )
    seen = {}

    def fake_loader(path, radius_m):
        seen["args"] = (path, radius_m)
        return _east_field()

    monkeypatch.setattr(egonemo, "load_cliff_map", fake_loader, raising=False)
    out = tmp_path / "out" / "errors.csv"
    status = main(
        [
            "predict",
            "--cliff-map",
            str(tmp_path / "map.csv"),
            "--tracks",
            str(tracks),
            "--method",
            "hmp",
            "cvm",
            "cliff-lhmp",
            "--horizons",
            "6",
            "12",
            "--out",
            str(out),
            "--set",
            "windows.future_steps=12",
        ]
    )
    assert status == 0
    assert seen["args"][1] == 1.0
    printed = capsys.readouterr().out
    assert "# resolved config (predict)" in printed and "cliff-lhmp" in printed
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 6


def test_predict_command_names_what_is_missing(capsys, tmp_path):
    assert main(["predict", "--checkpoint", "c.ckpt", "--data", "d", "--split", "unknown"]) == 2
    assert "--data d does not exist" in capsys.readouterr().err
    assert main(["predict", "--checkpoint", "c.ckpt"]) == 2
    assert "give tracks and a map" in capsys.readouterr().err
    # no map given: the packaged model would be used, but there is nothing to predict on
    assert main(["predict", "--data", str(tmp_path), "--split", "unknown"]) == 2
    assert "no sequences in split 'test_unknown'" in capsys.readouterr().err
    assert main(["predict", "--data", str(tmp_path), "--method", "cvm"]) == 2
    assert "no sequences in split 'test_unknown'" in capsys.readouterr().err
