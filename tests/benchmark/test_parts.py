"""The benchmark's parts on hand-made inputs: zones, terciles, tables, the cell store."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from egonemo.benchmark import scores, tables
from egonemo.benchmark.config import BenchmarkConfig
from egonemo.benchmark.run import needed_runs
from egonemo.benchmark.runs import RunSpec
from egonemo.benchmark.store import CellStore
from egonemo.config import ConfigError


@pytest.mark.parametrize(
    ("xy", "zone"),
    [
        ((0.0, 0.0), 0),
        ((2.5, -1.0), 0),  # the ring's outer edge belongs to it: [0, 2.5]
        ((2.51, 0.0), 1),
        ((-3.0, 4.9), 1),
        ((0.0, -5.0), 1),
        ((5.2, 5.2), 2),
        ((7.5, 0.0), 2),
        ((9.9, -7.6), 3),
        ((10.0, 10.0), 3),
        ((10.01, 0.0), -1),  # outside the crop
    ],
)
def test_zone_is_the_square_ring_of_the_larger_coordinate(
    xy: tuple[float, float], zone: int
) -> None:
    assert scores.zone_of(np.array([xy]))[0] == zone


def test_terciles_split_values_into_thirds() -> None:
    values = np.arange(9, dtype=float)  # quantiles at 2.67 and 5.33
    assert scores.tercile_of(values).tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert scores.tercile_of(np.zeros(0)).tolist() == []


def test_gap_is_the_share_of_floor_to_ceiling_closed() -> None:
    rows = [
        {"method": scores.FLOOR, "split": "a", "nll_moving": 2.0},
        {"method": scores.CEILING, "split": "a", "nll_moving": 0.0},
        {"method": "m", "split": "a", "nll_moving": 1.5},
        {"method": "m", "split": "b", "nll_moving": 1.5},  # no yardsticks there: no gap
    ]
    out = scores.with_gap(rows)
    assert out[2]["gap_closed"] == pytest.approx(0.25)
    assert "gap_closed" not in out[3] and "gap_closed" not in out[0]


def test_table_shows_mean_std_and_marks_the_best_method() -> None:
    t = tables.Table("t", "T", "caption", [tables.Column("A NLL", "a", "nll")])
    rows = [
        {"method": "floor", "split": "a", "nll": 0.5},  # a yardstick: never marked
        {"method": "m1", "split": "a", "nll": 1.0},
        {"method": "m1", "split": "a", "nll": 2.0},
        {"method": "m2", "split": "a", "nll": 1.2},
        {"method": "m3", "split": "b", "nll": 0.1},  # another split: not in this table
    ]
    tables.fill(t, rows, lambda r: r["method"], yardsticks=["floor"])
    md = tables.to_markdown(t)
    assert "| m1 | 1.50 (0.71) |" in md  # mean 1.5, sample std √0.5 = 0.707
    assert "| m2 | **1.20** |" in md
    assert "| floor | 0.50 |" in md and "m3" not in md
    csv_text = tables.to_csv([t])
    assert "t,m1,A NLL,a,nll,1.5,0.7071" in csv_text
    page = tables.to_html([t], "title", "preface", ["egonemo benchmark --data D"])
    assert '<td class="best">1.20</td>' in page and "<script" not in page


def test_empty_columns_are_dropped() -> None:
    cols = [tables.Column("A", "a", "nll"), tables.Column("SiT", "sit", "nll")]
    t = tables.fill(tables.Table("t", "T", "", cols), [{"method": "m", "split": "a", "nll": 1}],
                    lambda r: r["method"])  # fmt: skip
    assert [c.label for c in tables.drop_empty_columns(t).columns] == ["A"]


def test_a_cell_is_reused_until_its_key_changes(tmp_path: Path) -> None:
    store = CellStore(tmp_path)
    calls: list[int] = []

    def compute() -> list[dict[str, float]]:
        calls.append(1)
        return [{"nll": 1.0 + len(calls)}]

    assert store.cell("c", {"x": 1}, compute) == [{"nll": 2.0}]
    assert store.cell("c", {"x": 1}, compute) == [{"nll": 2.0}] and len(calls) == 1
    assert store.cell("c", {"x": 2}, compute) == [{"nll": 3.0}] and len(calls) == 2
    store.path("c").write_text("{ truncated")  # a damaged cell is recomputed
    assert store.cell("c", {"x": 2}, compute) == [{"nll": 4.0}]
    assert json.loads(store.path("c").read_text())["rows"] == [{"nll": 4.0}]


def test_needed_runs_train_each_variant_once() -> None:
    cfg = BenchmarkConfig(data="d", seeds=2, tables=("presets", "inputs", "reduced"))
    runs = needed_runs(cfg)
    assert len(runs) == len(set(runs))
    # five presets; Motion and Ours with every seed; both inputs for those two; the reduced
    # table's two presets × two training sets × two seeds
    assert len([r for r in runs if r.training == "full" and r.input == "points"]) == 5 + 2
    assert RunSpec("motion", "occupancy", 1) in runs
    assert RunSpec("motion-gs-freq-pni", "points", 1, "shorter durations") in runs
    quick = needed_runs(BenchmarkConfig(data="d", quick=True, tables=("existing",)))
    assert quick == [RunSpec("motion-gs-freq-pni", "points", 0), RunSpec("motion", "occupancy", 0)]


@pytest.mark.parametrize(
    ("key", "value"),
    [("seeds", 0), ("horizons", []), ("tables", ["nope"]), ("presets", ["ours"]),
     ("reduced_fraction", 1.0), ("network", "huge")],
)  # fmt: skip
def test_bad_settings_name_the_field(key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=key):
        BenchmarkConfig(data="d", **{key: value})  # type: ignore[arg-type]


def test_nan_metrics_are_stored_as_none() -> None:
    assert scores._finite(math.nan) is None and scores._finite(1.0) == 1.0


def test_known_star_is_the_papers_three_on_real_jrdb(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from egonemo.benchmark.config import JRDB_KNOWN_STAR
    from egonemo.benchmark.run import _known_star

    names = [*JRDB_KNOWN_STAR[:2], "bytes-cafe-2019-02-07_0"]
    known = [SimpleNamespace(sequence=n) for n in names]
    cfg = BenchmarkConfig(data="d")
    assert _known_star(cfg, tmp_path, known) == list(JRDB_KNOWN_STAR[:2])  # type: ignore[arg-type]
    (tmp_path / "splits.yaml").write_text("train: []\n")  # a synthetic world: every one
    assert _known_star(cfg, tmp_path, known) == sorted(names)  # type: ignore[arg-type]
    named = BenchmarkConfig(data="d", known_star=("bytes-cafe-2019-02-07_0", "absent_0"))
    assert _known_star(named, tmp_path, known) == ["bytes-cafe-2019-02-07_0"]  # type: ignore[arg-type]


def test_site_alignment_file(tmp_path: Path) -> None:
    from egonemo.benchmark.run import _read_alignment
    from egonemo.errors import DataError

    good = tmp_path / "align.yaml"
    good.write_text(
        "huang-2-2019-01-25_1:\n"
        "  huang-2-2019-01-25_0: [[0, -1, 0, 2], [1, 0, 0, 3], [0, 0, 1, 0], [0, 0, 0, 1]]\n"
    )
    train = {"huang-2-2019-01-25_0"}
    pose = _read_alignment(good, train)["huang-2-2019-01-25_1"]["huang-2-2019-01-25_0"]
    assert pose[0, 3] == 2.0 and pose[1, 0] == 1.0
    for text, problem in [
        ("x_1:\n  huang-2-2019-01-25_0: [[1, 0], [0, 1]]\n", "4×4"),
        ("x_1:\n  other_0: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n", "not a sequence"),
        ("x_1: [huang-2-2019-01-25_0]\n", "mapping"),
    ]:
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(DataError, match=rf"bad\.yaml.*{problem}"):
            _read_alignment(bad, train)


def test_places_drop_the_date() -> None:
    from egonemo.provenance import site_of as place_of

    assert place_of("gates-ai-lab-2019-02-08_0") == place_of("gates-ai-lab-2019-04-17_0")
    assert place_of("corridor-03-2026-01-10_1") == "corridor-03"
    assert place_of("Cafeteria_1") == "Cafeteria_1"


def test_site_map_is_seen_from_the_test_scan_through_the_alignment() -> None:
    """A flow heading +x in the training frame, whose frame is turned 90° in the test frame,
    heads +y in the test world; seen from a scan at the test origin, it heads +y too."""
    from egonemo.geometry import pose_from_xy_yaw
    from egonemo.yardsticks import SpeedFloor

    class East:  # heading 0 in its (training) frame, everywhere
        def query(self, xy: object) -> object:
            raise NotImplementedError

        def contains(self, xy: object) -> np.ndarray:
            return np.ones(len(np.asarray(xy).reshape(-1, 2)), dtype=bool)

        def log_prob(self, xy, speed, heading, heading_std_rad=None):  # type: ignore[no-untyped-def]
            return np.where(np.abs(np.asarray(heading)) < 0.1, 0.0, -10.0) + SpeedFloor(
                1.0, 0.1
            ).log_prob(xy, speed, heading)

    rec = type("R", (), {"world_T_base": np.eye(4)})()
    world_T_train = pose_from_xy_yaw(0.0, 0.0, math.pi / 2)
    field = scores.in_base_frame(East(), world_T_train)(rec)  # type: ignore[arg-type]
    lp = field.log_prob(np.zeros((2, 2)), np.ones(2), np.array([math.pi / 2, 0.0]))
    assert lp[0] > lp[1] + 9.0


def test_real_sites_move_training_samples_into_the_test_frame(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from types import SimpleNamespace

    from egonemo.benchmark.run import sites
    from egonemo.geometry import pose_from_xy_yaw

    def record(name: str) -> SimpleNamespace:
        return SimpleNamespace(
            sequence=name, frame_id=0, world_T_base=np.eye(4),
            sample_xy=np.array([[1.0, 0.0]]), sample_speed_mps=np.array([1.2]),
            sample_heading_rad=np.array([0.0]), sample_track_id=np.array([7]),
            sample_t_s=np.array([0.5]),
        )  # fmt: skip

    pose = pose_from_xy_yaw(2.0, 3.0, math.pi / 2)
    ctx = SimpleNamespace(
        by_split={"test_known": [record("a-2019-01-02_1"), record("b-2019-01-02_1")]},
        known_star=["a-2019-01-02_1", "b-2019-01-02_1"],
        train=[record("a-2019-01-01_0")],
        synthetic=False,
        alignment={"a-2019-01-02_1": {"a-2019-01-01_0": pose}},
    )
    (site,) = sites(ctx)  # type: ignore[arg-type]
    assert site.test_sequences == ("a-2019-01-02_1",)
    np.testing.assert_allclose(site.xy, [[2.0, 4.0]], atol=1e-12)
    np.testing.assert_allclose(site.heading_rad, [math.pi / 2])
    assert "no alignment for b-2019-01-02_1" in capsys.readouterr().out
    ctx.synthetic, ctx.alignment = True, {}  # a synthetic world: by place, frames shared
    (site,) = sites(ctx)  # type: ignore[arg-type]
    assert site.name == "a" and site.test_sequences == ("a-2019-01-02_1",)
    np.testing.assert_allclose(site.xy, [[1.0, 0.0]])
