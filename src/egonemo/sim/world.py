"""A synthetic dataset end to end: locations, sequences, splits, and the run of one sequence.

Seeds: every location ``l`` draws its layout and style from ``SeedSequence(seed,
spawn_key=(0, l))``, every sequence ``k`` there its crowd, robot, LiDAR noise, count sweeps
and label errors from ``SeedSequence(seed, spawn_key=(1, l, k))``. Sequences are independent
of each other and of the order they run in, so ``workers=N`` writes the same bytes as ``workers=1``.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import shutil
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from egonemo.config import (
    ConfigError,
    atomic_write_text,
    config_hash,
    config_to_dict,
    differing_keys,
    load_config,
    lookup_dotted,
    save_config,
)
from egonemo.errors import EgonemoError
from egonemo.geometry import FloatArray, pose_from_xy_yaw
from egonemo.jrdb_format import LIDARS, TEST_ROOTS, TRAIN_ROOTS
from egonemo.sim.crowd import SIT, Crowd, CrowdConfig, LocationStyle, draw_style
from egonemo.sim.labels import LabelConfig, annotate, labels_3d
from egonemo.sim.layouts import FAMILIES, Layout, make_layout
from egonemo.sim.lidar import (
    LidarConfig,
    Primitives,
    body_primitives,
    count_returns,
    scan,
    scan_rig,
)
from egonemo.sim.navigation import WalkGrid, build_grid
from egonemo.sim.robot import RobotConfig, plan_robot
from egonemo.sim.sensors import SensorConfig, draw_rig, jrdb_files
from egonemo.sim.writer import (
    PCD_FORMATS,
    TRACK_DTYPE,
    GroundTruth,
    write_calibration,
    write_frames_pc,
    write_ground_truth,
    write_labels,
    write_odometry,
    write_pointcloud,
    write_splits,
)

TRAIN_ROOT = TRAIN_ROOTS[0]
TEST_ROOT = TEST_ROOTS[0]
#: ``egonemo simulate`` leaves its resolved config in the dataset folder under this name.
WORLD_CONFIG_FILE = "simulate.yaml"
#: One small JSON file per finished sequence (its config hash and stats): what a rerun skips.
DONE_DIR = ".simulated"
SPLITS = (
    "train",
    "test_known",
    "test_unknown",
    "test_unknown_families",
    "test_unknown_locations",
)
"""The sequence lists of ``splits.yaml``; ``test_unknown`` is the union of the last two."""


@dataclass(frozen=True)
class SplitConfig:
    """How locations and sequences are divided into train and test.

    Two kinds of places are never used for training: every location of the held-out families
    (``test_unknown_families``) and some locations of the other families
    (``test_unknown_locations``); together they are ``test_unknown``.
    """

    test_families: tuple[str, ...] = ("cafe", "doorway")
    """Families held out of training. A named family that has no location in this dataset is
    replaced by the last family of ``families`` that has one and is not held out yet; at most
    half of the families with a location are held out (the rest train)."""
    test_unknown_fraction: float = 0.17
    """Share of the training families' locations kept out of training entirely (at least one
    where some family has two or more; only locations whose family keeps a training one)."""
    test_known_fraction: float = 0.3
    """Share of training locations whose last sequence is held out as a known-location test."""

    def __post_init__(self) -> None:
        for name in ("test_unknown_fraction", "test_known_fraction"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ConfigError(f"splits.{name}: expected a fraction in [0, 1)")
        for fam in self.test_families:
            if fam not in FAMILIES:
                raise ConfigError(
                    f"splits.test_families: '{fam}' is unknown; known: {', '.join(FAMILIES)}"
                )
        if len(set(self.test_families)) != len(self.test_families):
            raise ConfigError("splits.test_families: a family is named twice")


@dataclass(frozen=True)
class SimulateConfig:
    """Settings of ``egonemo simulate``."""

    out: str = "data/synthetic"
    """Folder the dataset is written to."""
    locations: int = 24
    """Number of distinct places (layouts). Families take them in turn, so unseen locations of
    trained families need more locations than families."""
    sequences_per_location: int = 2
    """Recordings per place (new crowd, robot and noise each time)."""
    duration_s: float = 60.0
    """Length of every sequence."""
    seed: int = 1
    """Master seed; the same seed writes byte-identical files. Seed 0 is the packaged models'
    training world (configs/pretrained-world.yaml), which no default uses; a checkpoint scored
    at its own training places says so (:mod:`egonemo.provenance`)."""
    workers: int = 1
    """Sequences simulated in parallel processes."""
    frame_rate_hz: float = 15.0
    """Label and odometry rate (JRDB: 15 Hz)."""
    lidar_every: int = 20
    """A point cloud every this many frames (what training uses)."""
    pcd_format: str = "binary_compressed"
    """PCD encoding: ascii, binary or binary_compressed (JRDB's)."""
    families: tuple[str, ...] = tuple(FAMILIES)
    """Layout families, assigned to locations in turn."""
    splits: SplitConfig = field(default_factory=SplitConfig)
    """Train / test division."""
    crowd: CrowdConfig = field(default_factory=CrowdConfig)
    """Pedestrians."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """The robot carrying the sensors."""
    lidar: LidarConfig = field(default_factory=LidarConfig)
    """The two VLP-16 LiDARs (and the noise of every rig's sensors)."""
    sensors: SensorConfig = field(default_factory=SensorConfig)
    """Which LiDAR rig records each sequence (default JRDB's two VLP-16s, unperturbed)."""
    labels: LabelConfig = field(default_factory=LabelConfig)
    """Which people are labelled, and how their boxes are drawn."""

    def __post_init__(self) -> None:
        if self.locations < 1:
            raise ConfigError("locations: expected at least 1")
        if self.sequences_per_location < 1:
            raise ConfigError("sequences_per_location: expected at least 1")
        if not self.duration_s > 0:
            raise ConfigError("duration_s: expected a positive duration")
        if self.workers < 1:
            raise ConfigError("workers: expected at least 1")
        if self.lidar_every < 1:
            raise ConfigError("lidar_every: expected at least 1")
        if self.pcd_format not in PCD_FORMATS:
            raise ConfigError(f"pcd_format: expected one of {', '.join(PCD_FORMATS)}")
        if not self.families:
            raise ConfigError("families: expected at least one layout family")
        for fam in self.families:
            if fam not in FAMILIES:
                raise ConfigError(f"families: '{fam}' is unknown; known: {', '.join(FAMILIES)}")
        if self.frame_rate_hz <= 0:
            raise ConfigError("frame_rate_hz: expected a positive rate")

    @property
    def n_frames(self) -> int:
        return max(1, round(self.duration_s * self.frame_rate_hz))


class SequenceSpec(NamedTuple):
    """One sequence to simulate."""

    name: str
    location: str
    location_index: int
    sequence_index: int
    family: str
    split_root: str
    split: str
    """``train``, ``test_known``, ``test_unknown_families`` or ``test_unknown_locations``."""


# --------------------------------------------------------------------------- plan


def location_name(family: str, index: int) -> str:
    date = datetime.date(2026, 1, 1) + datetime.timedelta(days=3 * index)
    return f"{family}-{index:02d}-{date.isoformat()}"


def location_families(cfg: SimulateConfig) -> list[str]:
    """The family of every location: ``cfg.families`` in turn."""
    return [cfg.families[i % len(cfg.families)] for i in range(cfg.locations)]


def held_out_families(cfg: SimulateConfig) -> tuple[str, ...]:
    """The families whose locations are all kept out of training (see ``SplitConfig``)."""
    present = list(dict.fromkeys(location_families(cfg)))
    wanted_count = min(len(cfg.splits.test_families), len(present) // 2)
    held = [f for f in cfg.splits.test_families if f in present][:wanted_count]
    for fam in reversed(present):  # stand-ins for named families without a location
        if len(held) >= wanted_count:
            break
        if fam not in held:
            held.append(fam)
    return tuple(f for f in present if f in held)


def plan_dataset(cfg: SimulateConfig) -> tuple[list[SequenceSpec], dict[str, Any]]:
    """Every sequence with its split, and the content of ``splits.yaml``.

    Deterministic for a seed: families take the locations in turn, the held-out families and
    the unknown locations (the last ones whose family keeps another training location) follow
    from the config alone, and the seed only picks the known-location test locations.
    """
    n = cfg.locations
    families = location_families(cfg)
    names = [location_name(f, i) for i, f in enumerate(families)]
    held = held_out_families(cfg)
    unknown_family = {i for i in range(n) if families[i] in held}
    candidates = [i for i in range(n) if i not in unknown_family]
    n_unknown = round(cfg.splits.test_unknown_fraction * len(candidates))
    if len(candidates) >= 2 and cfg.splits.test_unknown_fraction > 0:
        n_unknown = max(1, n_unknown)
    unknown_location: set[int] = set()
    for i in reversed(candidates):
        if len(unknown_location) == n_unknown:
            break
        others = [j for j in candidates if families[j] == families[i]]
        if any(j != i and j not in unknown_location for j in others):
            unknown_location.add(i)
    train_locs = [i for i in candidates if i not in unknown_location]
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(2,)))
    known: set[int] = set()
    if cfg.sequences_per_location >= 2 and train_locs:
        n_known = round(cfg.splits.test_known_fraction * len(train_locs))
        if cfg.splits.test_known_fraction > 0:
            n_known = max(1, n_known)
        known = {int(i) for i in rng.permutation(train_locs)[:n_known]}
    specs: list[SequenceSpec] = []
    lists: dict[str, list[str]] = {split: [] for split in SPLITS}
    for i in range(n):
        for k in range(cfg.sequences_per_location):
            seq = f"{names[i]}_{k}"
            if i in unknown_family:
                split, root = "test_unknown_families", TEST_ROOT
            elif i in unknown_location:
                split, root = "test_unknown_locations", TEST_ROOT
            elif i in known and k == cfg.sequences_per_location - 1:
                split, root = "test_known", TEST_ROOT
            else:
                split, root = "train", TRAIN_ROOT
            lists[split].append(seq)
            if split.startswith("test_unknown"):
                lists["test_unknown"].append(seq)
            specs.append(SequenceSpec(seq, names[i], i, k, families[i], root, split))
    train_families = [f for f in dict.fromkeys(families) if f not in held]
    splits = {
        **lists,
        "families": {"train": train_families, "held_out": list(held)},
        "locations": {names[i]: families[i] for i in range(n)},
        "split_roots": {split: TRAIN_ROOT if split == "train" else TEST_ROOT for split in SPLITS},
    }
    return specs, splits


def location_layout(cfg: SimulateConfig, spec: SequenceSpec) -> tuple[Layout, np.random.Generator]:
    """The layout of a location and the generator that continues to draw its style."""
    rng = np.random.default_rng(
        np.random.SeedSequence(cfg.seed, spawn_key=(0, spec.location_index))
    )
    return make_layout(spec.family, rng), rng


# --------------------------------------------------------------------------- one sequence


class SequenceStats(NamedTuple):
    sequence: str
    frames: int
    clouds: int
    people: int
    """Distinct track ids."""


def start_crowd(
    cfg: SimulateConfig,
    layout: Layout,
    style: LocationStyle,
    grid: WalkGrid,
    n_frames: int,
    crowd_seed: np.random.SeedSequence,
    robot_seed: np.random.SeedSequence,
) -> tuple[FloatArray, FloatArray, Crowd]:
    """The robot's route ``(T, 3)`` and velocity ``(T, 2)``, and a crowd after its warm-up."""
    dt = 1.0 / cfg.frame_rate_hz
    robot = plan_robot(grid, cfg.robot, n_frames, dt, np.random.default_rng(robot_seed))
    robot_vel = np.gradient(robot[:, :2], dt, axis=0) if n_frames > 1 else np.zeros((1, 2))
    crowd = Crowd(layout, grid, cfg.crowd, style, np.random.default_rng(crowd_seed))
    for _ in range(round(cfg.crowd.warmup_s / dt)):
        crowd.step(dt, robot[0, :2], np.zeros(2))
    return robot, robot_vel, crowd


def simulate_sequence(cfg: SimulateConfig, spec: SequenceSpec) -> SequenceStats:
    """Simulate one sequence and write all of its files under ``cfg.out``."""
    out = Path(cfg.out)
    split_root = out / spec.split_root
    layout, loc_rng = location_layout(cfg, spec)
    style = draw_style(layout, cfg.crowd, loc_rng)
    seq_seed = np.random.SeedSequence(
        cfg.seed, spawn_key=(1, spec.location_index, spec.sequence_index)
    )
    crowd_ss, robot_ss, lidar_ss, misc_ss, count_ss, label_ss, rig_ss, cloud_count_ss = (
        seq_seed.spawn(8)
    )
    rig = draw_rig(cfg.sensors, cfg.lidar, np.random.default_rng(rig_ss))
    misc = np.random.default_rng(misc_ss)
    base_height = float(misc.uniform(*cfg.robot.base_height_range_m))
    start_epoch = 1.7e9 + float(misc.integers(0, 30_000_000))

    grid = build_grid(layout, cfg.crowd.body_radius_m, cfg.crowd.grid_resolution_m)
    dt = 1.0 / cfg.frame_rate_hz
    n_frames = cfg.n_frames
    robot, robot_vel, crowd = start_crowd(cfg, layout, style, grid, n_frames, crowd_ss, robot_ss)

    lidar_rng = np.random.default_rng(lidar_ss)
    count_rng = np.random.default_rng(count_ss)
    cloud_count_rng = np.random.default_rng(cloud_count_ss)
    static = layout.primitives()
    cloud_frames = np.arange(0, n_frames, cfg.lidar_every)
    world_T_base = pose_from_xy_yaw(robot[:, 0], robot[:, 1], robot[:, 2])
    records: list[tuple[Any, ...]] = []
    points: list[npt.NDArray[np.int64]] = []  # per frame: returns on each person, -1: not counted
    for t in range(n_frames):
        if t > 0:
            crowd.step(dt, robot[t, :2], robot_vel[t])
        now = crowd.frame()
        for j in range(now.track_id.size):
            records.append(
                (
                    t,
                    t * dt,
                    now.track_id[j],
                    *now.xy[j],
                    *now.velocity[j],
                    now.facing_rad[j],
                    now.height_m[j],
                    now.mode[j],
                )
            )
        cloud = t % cfg.lidar_every == 0
        if not (cloud or t % cfg.labels.count_every == 0):
            points.append(np.full(now.track_id.size, -1, dtype=np.int64))
            continue
        speed = np.linalg.norm(now.velocity, axis=1)
        people = body_primitives(
            now.xy, now.facing_rad, speed, now.gait_phase_rad, now.height_m, now.mode == SIT
        )
        prims = Primitives.concat(static, people)
        scene_T_base = pose_from_xy_yaw(robot[t, 0], robot[t, 1], robot[t, 2], base_height)
        if cloud and not rig.jrdb:
            rig_scans = scan_rig(rig.sensors, scene_T_base, prims, layout.ceiling_z, lidar_rng)
            for lidar, part in jrdb_files(rig, rig_scans).items():
                write_pointcloud(split_root, lidar, spec.name, t, part, cfg.pcd_format)
            # who is labelled does not depend on the rig: count as JRDB's sensors would see
            hits = count_returns(
                cfg.lidar, scene_T_base, prims, layout.ceiling_z, now.track_id.size, cloud_count_rng
            )
        elif cloud:
            scans = scan(cfg.lidar, scene_T_base, prims, layout.ceiling_z, lidar_rng)
            hits = np.zeros(now.track_id.size, dtype=np.int64)
            for lidar in LIDARS:
                write_pointcloud(
                    split_root, lidar, spec.name, t, scans[lidar].points_lidar, cfg.pcd_format
                )
                owner = scans[lidar].owner
                hits += np.bincount(owner[owner >= 0], minlength=now.track_id.size)
        else:
            hits = count_returns(
                cfg.lidar, scene_T_base, prims, layout.ceiling_z, now.track_id.size, count_rng
            )
        points.append(hits)
    tracks = np.array(records, dtype=TRACK_DTYPE)
    num_points = np.concatenate(points) if points else np.zeros(0, dtype=np.int64)

    annotation = annotate(
        tracks, num_points, robot[:, :2], dt, cfg.labels, np.random.default_rng(label_ss)
    )
    labels = labels_3d(tracks, annotation, world_T_base, base_height, cloud_frames)
    write_labels(split_root, spec.name, labels)
    write_frames_pc(split_root, spec.name, cloud_frames, start_epoch + cloud_frames * dt)
    write_odometry(split_root, spec.name, world_T_base)
    write_calibration(split_root)
    write_ground_truth(
        out,
        GroundTruth(
            sequence=spec.name,
            location=spec.location,
            family=layout.family,
            variant=layout.variant,
            boxes=layout.boxes,
            box_kinds=np.array(layout.box_kinds, dtype=str),
            cylinders=layout.cylinders,
            cylinder_kinds=np.array(layout.cylinder_kinds, dtype=str),
            ceiling_z=layout.ceiling_z,
            region_xy=np.asarray(layout.region.exterior.coords),
            entrances=np.array(
                [(*e.centre_xy, e.inward_rad, e.width_m) for e in layout.entrances]
            ).reshape(-1, 4),
            attractors=np.array(
                [(*a.xy, a.facing_rad) for a in layout.attractors], dtype=float
            ).reshape(-1, 3),
            entrance_kinds=np.array([e.kind for e in layout.entrances], dtype=str),
            attractor_kinds=np.array([a.kind for a in layout.attractors], dtype=str),
            grid_origin_xy=np.asarray(grid.origin_xy),
            grid_resolution_m=grid.resolution_m,
            walkable=grid.free,
            tracks=tracks,
            robot_xy_yaw=robot,
            base_height_m=base_height,
            frame_dt_s=dt,
            lidar_frames=cloud_frames,
            split_root=spec.split_root,
            labelled=annotation.labelled,
            num_points=annotation.num_points,
            sensor_rig=rig.description,
        ),
    )
    return SequenceStats(spec.name, n_frames, cloud_frames.size, len(np.unique(tracks["track_id"])))


# --------------------------------------------------------------------------- dataset


def world_config(cfg: SimulateConfig) -> SimulateConfig:
    """The config as the world folder records it: where it went and how many processes wrote
    it change no byte of the data, so they are left out."""
    return dataclasses.replace(cfg, out=".", workers=1)


def finished_sequences(cfg: SimulateConfig) -> dict[str, SequenceStats]:
    """Sequences of ``cfg.out`` that a run with this config finished (their stats)."""
    h = config_hash(world_config(cfg))
    done: dict[str, SequenceStats] = {}
    folder = Path(cfg.out) / DONE_DIR
    if not folder.is_dir():
        return done
    for path in sorted(folder.glob("*.json")):
        try:
            raw = json.loads(path.read_text())
            if raw["config_hash"] == h:
                done[path.stem] = SequenceStats(*raw["stats"])
        except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError):
            continue  # a damaged marker: that sequence is simulated again
    return done


def simulate_dataset(
    cfg: SimulateConfig,
    progress: Callable[[SequenceStats], None] | None = None,
    force: bool = False,
) -> list[SequenceStats]:
    """Simulate every sequence of ``cfg`` (in parallel with ``cfg.workers``) and write splits.

    Resumable: a sequence that a run with the same config finished is not simulated again (the
    same seed gives the same bytes, so the result equals an uninterrupted run). A folder that
    holds a world made with another config is refused unless ``force``, which replaces it.
    """
    specs, splits = plan_dataset(cfg)
    out = Path(cfg.out)
    _claim_world_folder(cfg, force)
    done = finished_sequences(cfg)
    results: dict[str, SequenceStats] = {}
    for spec in specs:
        if spec.name in done:
            results[spec.name] = done[spec.name]
            if progress is not None:
                progress(done[spec.name])
    todo = [spec for spec in specs if spec.name not in done]
    h = config_hash(world_config(cfg))

    def finish(stats: SequenceStats) -> None:
        results[stats.sequence] = stats
        body = {"config_hash": h, "stats": list(stats)}
        atomic_write_text(out / DONE_DIR / f"{stats.sequence}.json", json.dumps(body) + "\n")
        if progress is not None:
            progress(stats)

    if cfg.workers == 1:
        for spec in todo:
            finish(simulate_sequence(cfg, spec))
    else:
        with ProcessPoolExecutor(max_workers=cfg.workers) as pool:
            futures = [pool.submit(simulate_sequence, cfg, spec) for spec in todo]
            for future in as_completed(futures):
                finish(future.result())
    write_splits(out, splits)
    return [results[s.name] for s in specs]


def _claim_world_folder(cfg: SimulateConfig, force: bool) -> None:
    """Check that ``cfg.out`` is empty, new, or this config's world; record the config there."""
    out = Path(cfg.out)
    recorded = out / WORLD_CONFIG_FILE
    mine = world_config(cfg)
    if recorded.is_file():
        try:
            theirs: SimulateConfig | None = load_config(SimulateConfig, recorded)
        except EgonemoError:
            theirs = None  # unreadable: another config as far as we can tell
        if theirs is None or config_hash(theirs) != config_hash(mine):
            if not force:
                differ = "unreadable" if theirs is None else _differences(theirs, mine)
                raise ConfigError(
                    f"{out} holds a world simulated with another config ({differ}); use "
                    f"another --out, or --force to replace it"
                )
            for name in (TRAIN_ROOT, TEST_ROOT, "ground_truth", DONE_DIR):
                shutil.rmtree(out / name, ignore_errors=True)
            (out / "splits.yaml").unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    save_config(mine, recorded)


def _differences(a: SimulateConfig, b: SimulateConfig, limit: int = 4) -> str:
    """The keys whose values differ, dotted (``crowd.max_walkers``), at most ``limit``."""
    da, db = config_to_dict(a), config_to_dict(b)
    keys = differing_keys(da, db)
    shown = ", ".join(
        f"{k}: {lookup_dotted(da, k)!r} there, {lookup_dotted(db, k)!r} here" for k in keys[:limit]
    )
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")
