"""Turn a dataset folder into a cache of scan records (``egonemo preprocess``).

Sequences are found in a JRDB-format folder (split roots with ``timestamps/<seq>``; real or
synthetic) or a SiT root (``<Place>/<Place>_<n>/velo``). Each sequence becomes one shard,
processed in its own task (``workers`` processes), written atomically, and entered in the
manifest with its split, the config hash, the stamps of its source files and the shard's size
and SHA-256. A rerun skips a sequence whose entry matches the config hash, whose files (and the
folders that list them) are unchanged and whose shard is intact, and redoes the rest (a damaged
shard is rebuilt and reported). A sequence that cannot be read is recorded with its error; the
others still process.

Only one preprocess writes a cache at a time (a lock in the cache folder; a second run waits),
and a cache belongs to one dataset folder: pointing it at another is refused unless ``force``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

from egonemo.config import check_number, config_hash, config_to_dict
from egonemo.data.cache import (
    ManifestEntry,
    cache_lock,
    file_stamps,
    load_manifest,
    shard_problem,
    write_manifest,
    write_shard,
)
from egonemo.data.jrdb import JrdbSequence, sequence_names, split_roots
from egonemo.data.motion import MotionConfig
from egonemo.data.odometry import DEFAULT_ODOMETRY_TOPIC
from egonemo.data.records import RecordConfig, build_scan_records
from egonemo.data.sequence import FirstPart, Sequence
from egonemo.data.sit import DEFAULT_FRAME_INTERVAL_S, SitSequence, find_scene, sit_scene_names
from egonemo.data.splits import dataset_splits, jrdb_split, sit_split
from egonemo.errors import DataError
from egonemo.jrdb_format import (
    LIDARS,
    calibration_path,
    frames_pc_path,
    labels_3d_path,
    odometry_path,
    rosbag_path,
)


@dataclass(frozen=True)
class SourceConfig:
    """Where and how sequences are read."""

    format: str = "auto"
    """``jrdb`` (JRDB layout, real or synthetic), ``sit``, or ``auto`` (whichever is found)."""
    odometry_topic: str = DEFAULT_ODOMETRY_TOPIC
    """nav_msgs/Odometry topic read from rosbags when there is no odometry JSON."""
    sit_frame_interval_s: float = DEFAULT_FRAME_INTERVAL_S
    """Seconds between SiT frames (unresolved: 0.2 s in a public converter; check your data)."""
    sequences: tuple[str, ...] = ()
    """Only these sequence names (empty: all found)."""
    duration_fraction: float = 1.0
    """Read only the first fraction of each sequence's time span (scans and boxes): 0.5 is the
    paper's reduced-data "shorter durations" (the first half of each sequence)."""

    def __post_init__(self) -> None:
        if self.format not in ("auto", "jrdb", "sit"):
            raise ValueError(f"format must be auto, jrdb or sit, not {self.format!r}")
        check_number("source.duration_fraction", self.duration_fraction, above=0.0, at_most=1.0)


@dataclass(frozen=True)
class PreprocessConfig:
    """Settings of ``egonemo preprocess``."""

    source: SourceConfig = field(default_factory=SourceConfig)
    """Reading the dataset."""
    motion: MotionConfig = field(default_factory=MotionConfig)
    """Tracks to motion samples."""
    records: RecordConfig = field(default_factory=RecordConfig)
    """Scan records: crop, maps, scan spacing."""

    def output_hash(self) -> str:
        """Hash of what shapes the cached records (the sequence filter does not).

        ``source.duration_fraction`` enters only when it cuts (< 1), so caches made before it
        existed stay current."""
        data = config_to_dict(
            dataclasses.replace(self, source=dataclasses.replace(self.source, sequences=()))
        )
        if self.source.duration_fraction == 1.0:
            del data["source"]["duration_fraction"]
        return config_hash(data)


@dataclass(frozen=True)
class SequenceTask:
    """One sequence to process."""

    key: str
    """Manifest key and shard stem: ``<split root>/<seq>`` or ``sit/<scene>``."""
    dataset: str
    root: Path
    """The JRDB split root, or the SiT scene folder."""
    name: str
    split: str

    def expected_files(self) -> list[Path]:
        """Files and folders whose appearance or change must trigger a rebuild."""
        if self.dataset == "sit":
            s = self.root
            return [s / "velo" / "concat" / "data", s / "label_3d", s / "ego_trajectory"]
        r, n = self.root, self.name
        return [
            frames_pc_path(r, n),
            labels_3d_path(r, n),
            odometry_path(r, n),
            rosbag_path(r, n),
            calibration_path(r),
            *(r / "pointclouds" / lidar / n for lidar in LIDARS),
        ]

    def open(self, cfg: PreprocessConfig) -> Sequence:
        seq: Sequence
        if self.dataset == "sit":
            seq = SitSequence(self.root, cfg.source.sit_frame_interval_s, cfg.motion)
        else:
            seq = JrdbSequence(
                self.root, self.name, odometry_topic=cfg.source.odometry_topic, motion=cfg.motion
            )
        if cfg.source.duration_fraction < 1.0:
            return FirstPart(seq, cfg.source.duration_fraction)
        return seq


@dataclass
class PreprocessSummary:
    """What a run did."""

    processed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    """Current already (config and source files unchanged)."""
    failed: dict[str, str] = field(default_factory=dict)
    damaged: dict[str, str] = field(default_factory=dict)
    """Sequences whose shard was damaged or not the one recorded (rebuilt), with the reason."""
    num_records: int = 0
    num_samples: int = 0
    warnings: list[str] = field(default_factory=list)
    elapsed_s: float = 0.0


def find_sequences(data_dir: Path, cfg: SourceConfig) -> list[SequenceTask]:
    """Every sequence of a dataset folder, with its split."""
    data_dir = Path(data_dir)
    tasks: list[SequenceTask] = []
    if cfg.format in ("auto", "jrdb"):
        from_dataset = dataset_splits(data_dir) or dataset_splits(data_dir.parent)
        for root in split_roots(data_dir):
            for name in sequence_names(root):
                split = jrdb_split(name, root, from_dataset)
                tasks.append(SequenceTask(f"{root.name}/{name}", "jrdb", root, name, split))
    if cfg.format == "sit" or (cfg.format == "auto" and not tasks):
        for name in sit_scene_names(data_dir):
            scene = find_scene(data_dir, name)
            tasks.append(SequenceTask(f"sit/{name}", "sit", scene, name, sit_split(name)))
    if cfg.sequences:
        tasks = [t for t in tasks if t.name in cfg.sequences]
    return tasks


def is_current(entry: ManifestEntry | None, task: SequenceTask, out: Path, h: str) -> bool:
    """Whether a manifest entry still describes the sequence's source files and config (the
    shard itself is checked by :func:`~egonemo.data.cache.shard_problem`)."""
    if entry is None or entry.config_hash != h or entry.error is not None:
        return False
    expected = [str(p) for p in task.expected_files()]
    if any(p not in entry.sources for p in expected):
        return False
    return file_stamps([Path(p) for p in entry.sources]) == entry.sources


def process_sequence(task: SequenceTask, cfg: PreprocessConfig, out: Path) -> ManifestEntry:
    """Read one sequence, cut its records and write its shard; errors go into the entry."""
    h = cfg.output_hash()
    try:
        seq = task.open(cfg)
        result = build_scan_records(seq, cfg.records)
        sources = file_stamps([*task.expected_files(), *seq.source_files()])
        shard, size, sha = None, None, None
        if result.records:
            shard = f"shards/{task.key}.npz"
            size, sha = write_shard(out / shard, seq.name, result.records, h)
    except Exception as err:  # any failure fails this sequence, not the run
        return failed_entry(task, h, err)
    return ManifestEntry(
        dataset=task.dataset,
        split=task.split,
        shard=shard,
        config_hash=h,
        sources=sources,
        shard_size=size,
        shard_sha256=sha,
        num_records=len(result.records),
        num_samples=sum(len(r.sample_xy) for r in result.records),
        num_dropped_points=result.num_dropped_points,
        num_single_frame_tracks=result.num_single_frame_tracks,
        warnings=tuple(result.warnings),
    )


def failed_entry(task: SequenceTask, h: str, err: BaseException) -> ManifestEntry:
    """The manifest entry of a sequence that could not be processed, with its error."""
    message = str(err)
    if not isinstance(err, DataError):  # not a named input error: say what it was
        message = f"{type(err).__name__}: {err} (unexpected; please report it)"
    try:
        sources = file_stamps(task.expected_files())
    except OSError:
        sources = {}
    return ManifestEntry(task.dataset, task.split, None, h, sources, error=message)


def preprocess(
    data_dir: Path,
    out: Path,
    cfg: PreprocessConfig,
    workers: int = 1,
    progress: bool = True,
    force: bool = False,
    on_wait: Callable[[Path], None] | None = None,
) -> PreprocessSummary:
    """Bring the cache at ``out`` up to date with the dataset at ``data_dir``.

    Holds the cache's lock throughout (``on_wait`` is told when another process holds it and
    this one waits). A cache made from another dataset folder is refused unless ``force``,
    which replaces it.
    """
    out = Path(out)
    with cache_lock(out, on_wait):
        return _preprocess(Path(data_dir).resolve(), out, cfg, workers, progress, force)


def _preprocess(
    data_dir: Path, out: Path, cfg: PreprocessConfig, workers: int, progress: bool, force: bool
) -> PreprocessSummary:
    from tqdm import tqdm

    start = time.perf_counter()
    tasks = find_sequences(data_dir, cfg.source)
    if not tasks:
        raise DataError(
            f"no sequences under {data_dir}: expected JRDB split roots (train_dataset_with_"
            f"activity/, test_dataset_without_labels/, ...) or SiT <Place>/<Place>_<n>/velo"
        )
    entries, made_from = load_manifest(out)
    if made_from is not None and made_from != str(data_dir) and not force:
        raise DataError(
            f"cache {out} was made from {made_from}, not {data_dir}; use another --out, or "
            f"--force to replace it (its shards are deleted)"
        )
    h = cfg.output_hash()
    if made_from is not None and made_from != str(data_dir):  # forced: start afresh
        for stale in entries.values():
            if stale.shard:
                (out / stale.shard).unlink(missing_ok=True)
        entries = {}
    summary = PreprocessSummary()
    todo = []
    for task in tasks:
        entry = entries.get(task.key)
        if is_current(entry, task, out, h):
            assert entry is not None
            problem = shard_problem(out, entry)
            if problem is None:
                summary.skipped.append(task.key)
                continue
            summary.damaged[task.key] = problem
        todo.append(task)
    if not cfg.source.sequences:  # forget sequences that are gone from the dataset
        for key in set(entries) - {t.key for t in tasks}:
            stale = entries.pop(key)
            if stale.shard:
                (out / stale.shard).unlink(missing_ok=True)
    config = config_to_dict(cfg)
    bar = tqdm(total=len(todo), desc="preprocess", unit="seq", disable=not progress)

    def finish(task: SequenceTask, entry: ManifestEntry) -> None:
        old = entries.get(task.key)
        if old is not None and old.shard and old.shard != entry.shard:
            (out / old.shard).unlink(missing_ok=True)
        entries[task.key] = entry
        write_manifest(out, h, config, entries, str(data_dir))
        if entry.error is not None:
            summary.failed[task.key] = entry.error
        else:
            summary.processed.append(task.key)
        bar.update(1)

    if workers <= 1 or len(todo) <= 1:
        for task in todo:
            finish(task, process_sequence(task, cfg, out))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(process_sequence, t, cfg, out): t for t in todo}
            for future in as_completed(futures):
                task = futures[future]
                try:
                    entry = future.result()
                except Exception as err:  # e.g. a worker killed for memory
                    entry = failed_entry(task, h, err)
                finish(task, entry)
    bar.close()
    write_manifest(out, h, config, entries, str(data_dir))
    for task in tasks:
        entry = entries[task.key]
        summary.num_records += entry.num_records
        summary.num_samples += entry.num_samples
        summary.warnings += [f"{task.key}: {w}" for w in entry.warnings]
    summary.elapsed_s = time.perf_counter() - start
    return summary
