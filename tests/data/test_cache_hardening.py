"""The cache under concurrent, damaged and mistaken use: locks, shard hashes, named failures."""

from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path

import pytest

from egonemo.cli import main
from egonemo.commands.preprocess import EXIT_SOME_FAILED
from egonemo.data.cache import Shard, cache_lock, read_manifest, shard_problem
from egonemo.data.dataset import DatasetConfig, ScanRecordDataset
from egonemo.data.preprocess import PreprocessConfig, preprocess
from egonemo.data.records import RecordConfig
from egonemo.errors import DataError

from .jrdb_fixture import small_dataset

EVERY_20 = PreprocessConfig(records=RecordConfig(scan_every=20))
EVERY_40 = PreprocessConfig(records=RecordConfig(scan_every=40))


def two_sequences(root: Path) -> Path:
    small_dataset(root)
    small_dataset(root, name="seq-b")
    return root


def test_a_second_preprocess_waits_for_the_first_and_leaves_a_consistent_cache(
    tmp_path: Path,
) -> None:
    data, out = two_sequences(tmp_path / "data"), tmp_path / "cache"
    preprocess(data, out, EVERY_20, progress=False)
    waiting = threading.Event()
    result: dict[str, object] = {}

    def second() -> None:
        result["summary"] = preprocess(
            data, out, EVERY_40, progress=False, on_wait=lambda _: waiting.set()
        )

    with cache_lock(out):  # another process is writing this cache
        thread = threading.Thread(target=second)
        thread.start()
        assert waiting.wait(10)
        thread.join(0.3)
        assert thread.is_alive()  # it waits rather than writing beside the holder
    thread.join(30)
    assert not thread.is_alive()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["records"]["scan_every"] == 40
    for entry in read_manifest(out).values():
        assert Shard(out / str(entry.shard)).config_hash == EVERY_40.output_hash()
        assert len(Shard(out / str(entry.shard))) == entry.num_records == 2


def test_a_shard_made_with_another_config_is_not_current(tmp_path: Path) -> None:
    """What two unlocked runs left behind: a manifest for scan_every=20 over a 40 shard."""
    data = two_sequences(tmp_path / "data")
    preprocess(data, tmp_path / "c20", EVERY_20, progress=False)
    preprocess(data, tmp_path / "c40", EVERY_40, progress=False)
    shard = "shards/train_dataset/seq-a.npz"
    shutil.copyfile(tmp_path / "c40" / shard, tmp_path / "c20" / shard)
    entry = read_manifest(tmp_path / "c20")["train_dataset/seq-a"]
    assert shard_problem(tmp_path / "c20", entry) is not None
    with pytest.raises(DataError, match=r"does not match .*manifest\.json"):
        ScanRecordDataset(tmp_path / "c20", DatasetConfig(splits=("train",))).record(0)
    again = preprocess(data, tmp_path / "c20", EVERY_20, progress=False)
    assert again.processed == ["train_dataset/seq-a"] and again.skipped == ["train_dataset/seq-b"]
    assert "manifest says" in again.damaged["train_dataset/seq-a"]
    assert len(Shard(tmp_path / "c20" / shard)) == 4


def test_an_entry_that_vouches_for_another_configs_shard_is_caught(tmp_path: Path) -> None:
    """Size and hash recorded for the shard on disk, but the shard embeds another config."""
    data = two_sequences(tmp_path / "data")
    preprocess(data, tmp_path / "c20", EVERY_20, progress=False)
    preprocess(data, tmp_path / "c40", EVERY_40, progress=False)
    key = "train_dataset/seq-a"
    shutil.copyfile(tmp_path / "c40" / f"shards/{key}.npz", tmp_path / "c20" / f"shards/{key}.npz")
    manifest_path = tmp_path / "c20" / "manifest.json"
    doc = json.loads(manifest_path.read_text())
    forty = json.loads((tmp_path / "c40" / "manifest.json").read_text())["sequences"][key]
    doc["sequences"][key].update(shard_size=forty["shard_size"], shard_sha256=forty["shard_sha256"])
    manifest_path.write_text(json.dumps(doc))
    problem = shard_problem(tmp_path / "c20", read_manifest(tmp_path / "c20")[key])
    assert problem is not None and f"made with config {EVERY_40.output_hash()}" in problem


def test_a_truncated_shard_is_rebuilt_and_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, out = two_sequences(tmp_path / "data"), tmp_path / "cache"
    preprocess(data, out, EVERY_20, progress=False)
    shard = out / "shards" / "train_dataset" / "seq-b.npz"
    good = shard.read_bytes()
    shard.write_bytes(good[: len(good) // 2])
    with pytest.raises(DataError, match=r"seq-b\.npz"):
        Shard(shard)
    argv = ["preprocess", "--data", str(data), "--out", str(out), "--scan-every", "20"]
    assert main([*argv, "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "rebuilt: train_dataset/seq-b" in text and "manifest says" in text
    assert "1 processed, 1 current" in text
    assert shard.read_bytes() == good  # the same bytes as the first build


def test_a_malformed_labels_entry_fails_its_sequence_and_the_rest_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = two_sequences(tmp_path / "data")
    bad = small_dataset(data, name="seq-bad")
    labels = data / bad.split / "labels" / "labels_3d" / "seq-bad.json"
    doc = json.loads(labels.read_text())
    first = sorted(doc["labels"])[0]
    doc["labels"][first] = ["not a box", *doc["labels"][first]]  # a string among the boxes
    labels.write_text(json.dumps(doc))
    for workers in ("1", "2"):
        out = tmp_path / f"cache-{workers}"
        argv = ["preprocess", "--data", str(data), "--out", str(out), "--workers", workers]
        assert main([*argv, "--no-progress"]) == EXIT_SOME_FAILED
        text = capsys.readouterr().out
        assert "2 processed" in text and "1 failed" in text
        assert "failed: train_dataset/seq-bad" in text
        assert "1 of 3 sequences failed" in text
        entries = read_manifest(out)  # the manifest holds all three, the failure with its error
        assert entries["train_dataset/seq-bad"].error is not None
        assert entries["train_dataset/seq-a"].num_records == 4


def test_the_cache_does_not_depend_on_how_the_path_was_typed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    two_sequences(tmp_path / "data")
    monkeypatch.chdir(tmp_path)
    first = preprocess(Path("data"), Path("cache"), EVERY_20, progress=False)
    assert len(first.processed) == 2
    again = preprocess(tmp_path / "data", tmp_path / "cache", EVERY_20, progress=False)
    assert again.processed == [] and len(again.skipped) == 2
    via_dots = preprocess(Path("data/../data/"), Path("cache"), EVERY_20, progress=False)
    assert via_dots.processed == []


def test_a_cache_of_another_dataset_is_refused_unless_forced(tmp_path: Path) -> None:
    data, out = two_sequences(tmp_path / "data"), tmp_path / "cache"
    other = tmp_path / "other"
    small_dataset(other, name="seq-z")
    preprocess(data, out, EVERY_20, progress=False)
    before = sorted(p.name for p in out.rglob("*.npz"))
    with pytest.raises(DataError, match=f"made from {data}.*--force"):
        preprocess(other, out, EVERY_20, progress=False)
    assert sorted(p.name for p in out.rglob("*.npz")) == before  # nothing deleted
    forced = preprocess(other, out, EVERY_20, progress=False, force=True)
    assert forced.processed == ["train_dataset/seq-z"]
    assert sorted(p.name for p in out.rglob("*.npz")) == ["seq-z.npz"]
    assert list(read_manifest(out)) == ["train_dataset/seq-z"]


def test_the_lock_is_released_when_its_holder_dies(tmp_path: Path) -> None:
    """An OS lock: a process killed while holding it leaves nothing that blocks the next run."""
    import subprocess
    import sys

    out = tmp_path / "cache"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from egonemo.data.cache import cache_lock\n"
            f"with cache_lock({str(out)!r}):\n    print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    with (
        pytest.raises(DataError, match="being written by another process"),
        cache_lock(out, timeout_s=0.2),
    ):
        pass
    holder.kill()
    holder.wait()
    with cache_lock(out, timeout_s=5):
        assert (out / ".lock").exists()
