"""Prediction on dataset sequences: windows from the labels, a map per scan, pooled scoring."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import egonemo
from egonemo import cli
from egonemo.data.sequence import Boxes, Scan
from egonemo.data.sequence import Sequence as DataSequence
from egonemo.mixture import SWGMM
from egonemo.predict.evaluate import WindowMap, evaluate
from egonemo.predict.on_dataset import (
    SequenceMaps,
    open_split,
    pool_windows,
    predict_on_sequences,
    sequence_windows,
)
from egonemo.predict.tracks import WindowConfig
from egonemo.reference import ConstantField

WINDOWS = WindowConfig(future_steps=6, stride_steps=3)


def test_maps_come_from_the_nearest_scan(world: Path) -> None:
    (seq,) = open_split(world, "test_unknown")
    calls: list[int] = []
    field = ConstantField(SWGMM([1.0], [1.0], [0.0], [[[0.1, 0.0], [0.0, 0.1]]]))

    def field_of_scan(points: np.ndarray) -> egonemo.MoDField:
        calls.append(len(points))
        return field

    maps = SequenceMaps(seq, field_of_scan)
    t = seq.timestamps_s
    assert maps.scan_index(t[1] + 0.4 * (t[2] - t[1])) == 1
    assert maps.scan_index(t[1] + 0.6 * (t[2] - t[1])) == 2
    first = maps(t[2])
    np.testing.assert_allclose(first.map_T_tracks @ seq.world_T_base[2], np.eye(4), atol=1e-12)
    maps(t[2] + 0.01)
    assert len(calls) == 1  # cached per scan


def test_windows_outside_the_map_are_counted_not_predicted(world: Path) -> None:
    (seq,) = open_split(world, "test_unknown")
    far = ConstantField(SWGMM([1.0], [1.0], [0.0], [[[0.1, 0.0], [0.0, 0.1]]]))

    class Band(ConstantField):  # support only where base-frame y > 0
        def contains(self, xy):  # type: ignore[no-untyped-def]
            return np.asarray(xy)[:, 1] > 0

    band = Band(far.mixture)
    _, pooled = predict_on_sequences(
        [seq], ["hmp"], [3], field_of_scan=lambda p: band, windows=WINDOWS
    )
    assert pooled.outside_map > 0 and len(pooled.windows.track_id) > 0
    everything, _ = sequence_windows(seq, WINDOWS)
    assert pooled.outside_map + len(pooled.windows.track_id) == len(everything.track_id)
    maps = SequenceMaps(seq, lambda p: band)
    for xy, t in zip(pooled.windows.observed_xy[:, -1], pooled.windows.t_now_s, strict=True):
        pose = maps(float(t - 0.0 + seq.timestamps_s[0])).map_T_tracks  # first block: no shift
        assert (pose[:2, :2] @ xy + pose[:2, 3])[1] > 0


def test_pooled_cvm_equals_per_sequence_cvm(world: Path) -> None:
    sequences = open_split(world, "train") + open_split(world, "test_unknown")
    results, pooled = predict_on_sequences(sequences, ["cvm"], [3, 6], windows=WINDOWS)
    per_seq = []
    for seq in sequences:
        windows, _ = sequence_windows(seq, WINDOWS)
        field = ConstantField(SWGMM([1.0], [1.0], [0.0], [[[0.1, 0.0], [0.0, 0.1]]]))
        per_seq.append(
            (len(windows.track_id), evaluate(windows, lambda _t, f=field: f, "cvm", [3, 6], 1 / 3))
        )
    assert len(pooled.windows.track_id) == sum(n for n, _ in per_seq) > 0
    (pooled_result,) = results
    scored = [r.summary.num_scored[0] for _, r in per_seq]
    expected = sum(n * r.summary.ade_min[0] for n, (_, r) in zip(scored, per_seq, strict=True) if n)
    assert pooled_result.summary.ade_min[0] == pytest.approx(expected / sum(scored))


def test_predict_command_with_a_checkpoint(
    world: Path, checkpoint: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ade.csv"
    status = cli.main(
        ["predict", "--checkpoint", str(checkpoint), "--data", str(world), "--split", "unknown",
         "--method", "hmp", "cliff-lhmp", "cvm", "--horizons", "3", "6",
         "--set", "windows.future_steps=6", "--out", str(out)]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert "split test_unknown" in printed
    assert re.search(r"\d+ windows start outside their map \(not predicted\)", printed)
    lines = out.read_text().splitlines()
    assert len(lines) == 1 + 3 * 2  # header + 3 methods x 2 horizons
    values = [float(v) for line in lines[1:] for v in line.split(",")[3:7]]
    assert all(math.isfinite(v) for v in values)


class _FakeSequence(DataSequence):
    """Scans at ``scan_times_s`` (each a single point marking its sequence and index), one
    pedestrian walking along x between ``track_times_s``."""

    def __init__(self, name: str, scan_times_s: np.ndarray, track_times_s: np.ndarray, tid: int):
        super().__init__()
        self.name, self.dataset = name, "jrdb"
        self.frame_ids = np.arange(len(scan_times_s))
        self.timestamps_s = scan_times_s
        self.world_T_base = np.repeat(np.eye(4)[None], len(scan_times_s), 0)
        self.world_T_base[:, 0, 3] = scan_times_s  # a pose unique to each scan
        self.warnings = []
        self._track_t, self._tid = track_times_s, tid

    def read_scan(self, i: int) -> Scan:
        return Scan(np.array([[self.timestamps_s[i], 0, 0, 0]], dtype=np.float32), 0)

    def boxes(self) -> Boxes:
        n = len(self._track_t)
        f = np.zeros(n)
        xy = np.stack([self._track_t - self._track_t[0], f], -1)
        return Boxes(self._track_t, np.arange(n), np.full(n, self._tid), xy, f, f, f, f)

    def source_files(self) -> list[Path]:
        return []


def test_a_window_before_the_first_scan_gets_its_own_sequences_first_map() -> None:
    a = _FakeSequence("a", 100.0 + np.arange(11.0), 100.0 + np.arange(0, 10.01, 0.25), tid=1)
    # Labels of b begin 6 s before its first readable scan.
    b = _FakeSequence("b", 300.0 + np.arange(11.0), 294.0 + np.arange(0, 16.01, 0.25), tid=2)
    scans: list[float] = []

    def field_of_scan(points: np.ndarray) -> ConstantField:
        scans.append(float(points[0, 0]))
        return ConstantField(SWGMM([1.0], [1.0], [0.0], [[[0.1, 0.0], [0.0, 0.1]]]))

    cfg = WindowConfig(future_steps=6, stride_steps=3)
    pooled = pool_windows([a, b], field_of_scan, cfg)
    w = pooled.windows
    early = np.flatnonzero(w.track_id == 2)[0]  # b's first window: 2 s after its labels begin
    entry = pooled.map_for(float(w.t_now_s[early]))
    assert isinstance(entry, WindowMap)
    assert scans[-1] == 300.0  # b's first scan, not a's last
    np.testing.assert_allclose(entry.map_T_tracks[0, 3], -300.0)
    for i in range(len(w.t_now_s)):  # and every window maps into its own sequence
        entry = pooled.map_for(float(w.t_now_s[i]))
        assert isinstance(entry, WindowMap)
        offset = -entry.map_T_tracks[0, 3]
        assert (offset >= 300.0) == (w.track_id[i] == 2)
