"""Training places: what checkpoints record, and the warning when a model is scored on them."""

from __future__ import annotations

from pathlib import Path

import pytest

from egonemo.demo import FULL, QUICK, DemoConfig, demo_world
from egonemo.provenance import (
    MAX_NAMED,
    overlap_warning,
    place_keys,
    place_of,
    read_training_places,
    trained_places_scored,
    world_training_places,
)
from egonemo.sim.world import SimulateConfig, plan_dataset

CONFIGS = Path(__file__).parents[1] / "configs"


@pytest.mark.parametrize(
    ("sequence", "place"),
    [
        ("cafe-18-2026-02-24_0", "cafe-18-2026-02-24"),
        ("train/cafe-18-2026-02-24_1", "cafe-18-2026-02-24"),
        ("packard-poster-session-2019-03-20_2", "packard-poster-session-2019-03-20"),
        ("lobby", "lobby"),
    ],
    ids=["synthetic", "cache-key", "jrdb", "no-index"],
)
def test_a_place_is_the_sequence_name_without_its_recording_index(
    sequence: str, place: str
) -> None:
    assert place_of(sequence) == place


def test_place_keys_are_distinct_and_sorted() -> None:
    keys = place_keys("jrdb", ["b_1", "a_0", "b_0", "train/a_2"])
    assert keys == ["jrdb/a", "jrdb/b"]


def test_a_worlds_training_places_are_its_train_split_places(tmp_path: Path) -> None:
    path = tmp_path / "world.yaml"
    path.write_text(
        "locations: 6\nsequences_per_location: 2\nseed: 3\nfamilies: [corridor, cafe]\n"
    )
    places = world_training_places(path)
    specs, splits = plan_dataset(SimulateConfig(locations=6, seed=3, families=("corridor", "cafe")))
    # cafe is held out whole; one of the three corridors is a new place; two train.
    assert splits["families"]["held_out"] == ["cafe"]
    (new,) = {s.location for s in specs if s.split == "test_unknown_locations"}
    trained = sorted({s.location for s in specs if s.family == "corridor"} - {new})
    assert places == [f"synthetic-seed3/{name}" for name in trained] and len(places) == 2


def packaged_places(name: str) -> list[str]:
    from egonemo.pretrained import pretrained_checkpoint

    places = read_training_places(pretrained_checkpoint(name))
    assert places is not None, f"{name} records no training places"
    return places


def demo_test_sequences(seed: int) -> dict[str, list[str]]:
    """The sequences of the full demo's test splits, by split."""
    cfg = demo_world(DemoConfig(seed=seed), FULL, Path("unused"))
    specs, _ = plan_dataset(cfg)
    by_split: dict[str, list[str]] = {}
    for s in specs:
        if s.split != "train":
            by_split.setdefault(s.split, []).append(s.name)
    return by_split


def test_the_packaged_models_record_the_worlds_of_their_configs() -> None:
    first = world_training_places(CONFIGS / "pretrained-world.yaml")
    second = world_training_places(CONFIGS / "pretrained-world-1280.yaml")
    assert len(first) == 249 and len(second) == 998  # 320 and 1,280 places, 2 of 15 held out
    assert packaged_places("egonemo-synth-v1") == first
    assert packaged_places("egonemo-synth-edge") == first
    assert packaged_places("egonemo-synth-v2") == sorted(set(first) | set(second))
    third = world_training_places(CONFIGS / "pretrained-world-v3.yaml")
    assert third == second  # world v3: the same layouts and splits, their traffic drawn anew
    assert packaged_places("egonemo-synth") == sorted(set(first) | set(second) | set(third))
    assert all(key.startswith("synthetic-seed0/") for key in second)
    assert not any("/cafe-" in key or "/doorway-" in key for key in second)  # held out


def test_the_demo_world_is_none_of_the_packaged_models_places_by_default() -> None:
    trained = packaged_places("egonemo-synth")
    assert DemoConfig().seed != 0 and SimulateConfig().seed != 0
    default = demo_test_sequences(DemoConfig().seed)
    assert trained_places_scored(trained, f"synthetic-seed{DemoConfig().seed}", default) == {}
    # The same world at seed 0: its new places of trained families (the last of each family,
    # indices 65–79) are training places of the 320- and 1,280-place worlds; the held-out
    # families are nobody's training places, and the known split is not checked.
    seed0 = demo_test_sequences(0)
    found = trained_places_scored(trained, "synthetic-seed0", seed0)
    assert set(found) == {"test_unknown_locations"}
    new_places = {place_of(s) for s in seed0["test_unknown_locations"]}
    assert {k.rsplit("/", 1)[-1] for k in found["test_unknown_locations"]} == new_places
    message = overlap_warning("egonemo-synth", found)
    assert message is not None and "not zero-shot" in message and "synthetic-seed0" in message
    assert f"test_unknown_locations: {len(new_places)} place(s)" in message


def test_a_site_recorded_on_another_day_is_a_training_place() -> None:
    # JRDB records one site on several days: the same room, another date in the name.
    trained = ["jrdb/gates-ai-lab-2019-02-08", "jrdb/bytes-cafe-2019-02-07"]
    scored = {"test": ["gates-ai-lab-2019-04-17_0", "packard-poster-session-2019-03-20_1"]}
    assert trained_places_scored(trained, "jrdb", scored) == {
        "test": ["jrdb/gates-ai-lab-2019-04-17"]
    }
    assert trained_places_scored(trained, "sit", scored) == {}  # another world


def test_the_warning_names_a_few_places_and_counts_the_rest() -> None:
    keys = [f"w/p{i}" for i in range(MAX_NAMED + 3)]
    message = overlap_warning("m", {"test_unknown": keys})
    assert message is not None
    assert ", ".join(f"p{i}" for i in range(MAX_NAMED)) + " and 3 more" in message
    assert overlap_warning("m", {}) is None


def test_the_quick_demo_world_is_not_the_packaged_models_either() -> None:
    trained = set(packaged_places("egonemo-synth"))
    cfg = demo_world(DemoConfig(quick=True), QUICK, Path("unused"))
    specs, _ = plan_dataset(cfg)
    assert not trained & set(place_keys(f"synthetic-seed{cfg.seed}", (s.name for s in specs)))
