"""Which places a checkpoint learnt from, and a warning when it is scored on one of them.

A score at a "new place" means nothing if the model was trained there. Every checkpoint that
``egonemo train`` writes records its *training places*: the sorted keys ``WORLD/PLACE`` of the
places of its training split, where

- WORLD is ``synthetic-seed<S>`` for a world of ``egonemo simulate`` (its dataset folder holds
  ``simulate.yaml``): a place's layout is drawn from the world's seed and the place's index
  alone (:func:`egonemo.sim.world.location_layout`), so two worlds of one seed share the places
  of the same name whatever their size; otherwise the dataset's kind (``jrdb``, ``sit``);
- PLACE is the sequence name without its final ``_k`` (JRDB's naming; one place, several
  recordings).

Places are compared by their *site* (:func:`site_of`: the date dropped too), since JRDB records
one site on several days (``gates-ai-lab-2019-02-08`` and ``gates-ai-lab-2019-04-02``).

``egonemo evaluate`` and ``egonemo benchmark`` compare the places they score with the
checkpoint's and warn, naming them (:func:`overlap_warning`). The known-place split
(``test_known``, and the benchmark's Known* in it) is left out of the comparison: its places
are training places by design.
Checkpoints written before training places were recorded carry none and are not checked;
:func:`world_training_places` gives the record of a synthetic world from its config alone,
which is how the packaged models got theirs (``egonemo export --training-world``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from egonemo.errors import CheckpointError

KNOWN_SPLITS = ("test_known", "known_star")
"""The splits whose places are training places by design (the known-place test and the
benchmark's Known*, a part of it): not checked."""

MAX_NAMED = 6
"""How many overlapping places a warning names before it counts the rest."""


def place_of(sequence: str) -> str:
    """The place a sequence was recorded at: its name (any ``<split root>/`` prefix dropped)
    without the final ``_k``."""
    name = sequence.rsplit("/", 1)[-1]
    return name.rsplit("_", 1)[0]


def site_of(name: str) -> str:
    """The site of a place or sequence, its date and take dropped:
    ``gates-ai-lab-2019-02-08_0`` → ``gates-ai-lab`` (JRDB records a site on several days),
    ``corridor-03-2026-01-10_1`` → ``corridor-03``."""
    return re.sub(r"-\d{4}-\d{2}-\d{2}(_\d+)?$", "", name)


def synthetic_world(seed: int) -> str:
    """The WORLD part of the place keys of a synthetic world of this seed."""
    return f"synthetic-seed{seed}"


def dataset_world(data_dir: str | Path | None, dataset: str) -> str:
    """The WORLD part of the place keys of a dataset folder (``dataset``: its kind, e.g.
    ``jrdb``): ``synthetic-seed<S>`` when the folder was written by ``egonemo simulate``."""
    from egonemo.sim.world import WORLD_CONFIG_FILE

    if data_dir is not None and (Path(data_dir) / WORLD_CONFIG_FILE).is_file():
        from egonemo.sim.rule import load_world_config

        return synthetic_world(load_world_config(data_dir).seed)
    return dataset


def place_keys(world: str, sequences: Iterable[str]) -> list[str]:
    """The sorted distinct ``WORLD/PLACE`` keys of sequences of one world."""
    return sorted({f"{world}/{place_of(s)}" for s in sequences})


def cache_world(cache: str | Path) -> str:
    """The WORLD of a preprocessed cache: from the dataset folder it was made from."""
    from egonemo.data.cache import load_manifest

    entries, source = load_manifest(Path(cache))
    kinds = {e.dataset for e in entries.values()}
    return dataset_world(source, kinds.pop() if len(kinds) == 1 else "unknown")


def world_training_places(config_path: str | Path) -> list[str]:
    """The training places of the synthetic world that ``config_path`` (an ``egonemo simulate``
    config) describes, from the config alone (no sequence is simulated)."""
    from egonemo.config import load_config
    from egonemo.sim.world import SimulateConfig, plan_dataset

    cfg = load_config(SimulateConfig, Path(config_path))
    specs, _ = plan_dataset(cfg)
    return place_keys(synthetic_world(cfg.seed), (s.name for s in specs if s.split == "train"))


def checkpoint_training_places(payload: dict[str, object], source: str) -> list[str] | None:
    """The training places a checkpoint payload records (None: it records none)."""
    places = payload.get("training_places")
    if places is None:
        return None
    if not isinstance(places, list) or not all(isinstance(p, str) for p in places):
        raise CheckpointError(f"checkpoint {source}: training_places is not a list of strings")
    return places


def read_training_places(checkpoint: str | Path) -> list[str] | None:
    """The training places that a checkpoint file records (None: it records none)."""
    from egonemo.model.estimator import load_checkpoint

    payload, _ = load_checkpoint(checkpoint)
    return checkpoint_training_places(payload, str(checkpoint))


def trained_places_scored(
    training_places: Sequence[str], world: str, sequences_by_split: Mapping[str, Sequence[str]]
) -> dict[str, list[str]]:
    """Per split (the known-place splits left out), the scored places whose site is a training
    place's, sorted; splits without any are left out."""
    trained = {_site_key(key) for key in training_places}
    found: dict[str, list[str]] = {}
    for split, sequences in sequences_by_split.items():
        if split in KNOWN_SPLITS:
            continue
        hits = [key for key in place_keys(world, sequences) if _site_key(key) in trained]
        if hits:
            found[split] = hits
    return found


def _site_key(key: str) -> str:
    world, _, place = key.rpartition("/")
    return f"{world}/{site_of(place)}"


def overlap_warning(model: str, found: dict[str, list[str]]) -> str | None:
    """The warning that ``model`` is scored at places it was trained on (None: it is not)."""
    if not found:
        return None
    parts = []
    for split, keys in found.items():
        named = ", ".join(k.rsplit("/", 1)[-1] for k in keys[:MAX_NAMED])
        more = f" and {len(keys) - MAX_NAMED} more" if len(keys) > MAX_NAMED else ""
        parts.append(f"{split}: {len(keys)} place(s) ({named}{more})")
    world = next(iter(found.values()))[0].rsplit("/", 1)[0]
    return (
        f"warning: {model} was trained at places that it is now scored on ({world}; "
        + "; ".join(parts)
        + "): these scores are not zero-shot; score it on a world of another seed"
    )
