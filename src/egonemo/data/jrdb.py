"""JRDB on disk (the real downloads, the DR-SPAAM/HST renamings, and the synthetic world).

Layout (see :mod:`egonemo.jrdb_format`): a split root holds ``pointclouds``, ``labels/labels_3d``,
``timestamps/<seq>/frames_pc.json``, ``calibration/defaults.yaml`` and odometry as
``odometry/<seq>.json`` or ``rosbags/<seq>.bag``.

Frames: ``frames_pc.json`` lists the frames that have clouds (all of them in real JRDB, every
20th in the synthetic world); these are the scans ``i`` of the sequence. Labels exist for every
frame index from 0; a label frame that is not listed takes its time from the listed timestamps
interpolated linearly over ``frame_id`` (exact for real JRDB) and its pose from odometry at that
frame when present, else SE(2)-interpolated between the nearest frames with odometry.

Corrupt input: every reader raises :class:`~egonemo.errors.DataError` naming the file, the
frame or entry, the label and the field, and what was expected (a NaN or infinite number, a
label that is not an object, a frame listed twice...). A scan none of whose points is finite
is an error naming the frame and file. Pedestrian boxes farther than
:data:`~egonemo.data.frequency.MAX_BOX_RANGE_M` from the sensor or larger than
:data:`~egonemo.data.frequency.MAX_BOX_EXTENT_M` are left out with a warning.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from egonemo.data.frequency import implausible_boxes, left_out_boxes_warning
from egonemo.data.motion import MotionConfig
from egonemo.data.odometry import (
    DEFAULT_ODOMETRY_TOPIC,
    interpolate_poses,
    read_hst_odometry,
    read_rosbag_odometry,
)
from egonemo.data.pcd import read_pcd
from egonemo.data.sequence import Boxes, Scan, Sequence
from egonemo.errors import DataError
from egonemo.geometry import transform_points, wrap_angle, yaw_from_pose
from egonemo.jrdb_format import (
    CALIBRATION_KEYS,
    JRDB_CALIBRATION,
    LIDARS,
    MAX_FRAME_INDEX,
    TEST_ROOTS,
    TRAIN_ROOTS,
    LidarCalibration,
    calibration_path,
    frame_index,
    frames_pc_path,
    json_number,
    labels_3d_path,
    odometry_path,
    rosbag_path,
)


class FrameEntry(NamedTuple):
    """One entry of ``frames_pc.json``."""

    frame_id: int
    timestamp_s: float
    files: dict[str, str]
    """PCD file name (the url's basename) per LiDAR name."""


# --------------------------------------------------------------------------- locating


def split_roots(root: Path) -> list[Path]:
    """The JRDB split roots under ``root`` (or ``[root]`` when it is a split root itself)."""
    root = Path(root)
    if (root / "timestamps").is_dir() or (root / "pointclouds").is_dir():
        return [root]
    return [root / r for r in (*TRAIN_ROOTS, *TEST_ROOTS) if (root / r).is_dir()]


def sequence_names(split_root: Path) -> list[str]:
    """Sequences of a split root: those with ``timestamps/<seq>/frames_pc.json``, sorted."""
    ts = Path(split_root) / "timestamps"
    if not ts.is_dir():
        return []
    return sorted(p.name for p in ts.iterdir() if (p / "frames_pc.json").is_file())


def find_split_root(root: Path, name: str) -> Path:
    """The split root under ``root`` that holds sequence ``name``."""
    roots = split_roots(root)
    for split_root in roots:
        if frames_pc_path(split_root, name).is_file():
            return split_root
    looked = ", ".join(str(frames_pc_path(r, name)) for r in roots) or (
        f"no split root ({', '.join((*TRAIN_ROOTS, *TEST_ROOTS))}) under {root}"
    )
    raise DataError(f"JRDB sequence {name!r} not found (looked for {looked})")


# --------------------------------------------------------------------------- files


def read_calibration(split_root: Path) -> tuple[dict[str, LidarCalibration], list[str]]:
    """The LiDAR calibration of ``calibration/defaults.yaml`` and any warnings.

    A missing file falls back to the released JRDB values, with a warning.
    """
    path = calibration_path(split_root)
    if not path.is_file():
        return dict(JRDB_CALIBRATION), [f"{path} missing; using the released JRDB calibration"]
    expected = (
        "expected calibrated.{lidar_upper_to_rgb,lidar_lower_to_rgb}.{translation,rotation} "
        "(3 numbers each)"
    )
    try:
        raw = yaml.safe_load(path.read_bytes())
    except (OSError, yaml.YAMLError, ValueError, RecursionError) as err:
        problem = getattr(err, "strerror", None) or " ".join(str(err).split())[:300]
        raise DataError(f"calibration {path} is not readable YAML ({problem}); {expected}") from err
    section = raw.get("calibrated") if isinstance(raw, Mapping) else None
    if not isinstance(section, Mapping):
        raise DataError(f"calibration {path}: no 'calibrated' mapping; {expected}")
    calib = {}
    for lidar, key in CALIBRATION_KEYS.items():
        entry = section.get(key)
        if not isinstance(entry, Mapping):
            raise DataError(f"calibration {path}: calibrated.{key} missing; {expected}")
        values = {}
        for name in ("translation", "rotation"):
            triple = _three_numbers(entry.get(name))
            if triple is None:
                raise DataError(
                    f"calibration {path}: calibrated.{key}.{name} is {_short(entry.get(name))}; "
                    "expected 3 finite numbers"
                )
            values[name] = triple
        calib[lidar] = LidarCalibration(values["translation"], values["rotation"])
    return calib, []


def _three_numbers(value: object) -> tuple[float, float, float] | None:
    if not isinstance(value, list) or len(value) != 3:
        return None
    a, b, c = (json_number(v) for v in value)
    return None if a is None or b is None or c is None else (a, b, c)


def read_frames_pc(path: Path) -> list[FrameEntry]:
    """Entries of a ``frames_pc.json``, sorted by frame id (``frame_id`` string or int).

    Raises :class:`DataError` naming the file and the entry or frame for a malformed entry, a
    timestamp that is not a finite number, or a frame listed twice.
    """
    raw = _read_json(path, "timestamps")
    data = raw.get("data") if isinstance(raw, Mapping) else None
    if not isinstance(data, list):
        raise DataError(f'timestamps {path}: expected {{"data": [...]}}')
    entries = []
    first_entry: dict[int, int] = {}
    for n, item in enumerate(data):
        where = f"timestamps {path}: entry {n}"
        if not isinstance(item, Mapping):
            raise DataError(
                f"{where} is {_short(item)}; expected an object with frame_id, timestamp and "
                "pointclouds [{name, url}]"
            )
        frame_id = frame_index(item.get("frame_id"))
        if frame_id is None:
            raise DataError(
                f"{where}: frame_id {_short(item.get('frame_id'))} is not a frame index "
                f"(an integer 0 ≤ i < {MAX_FRAME_INDEX}, or its digits)"
            )
        where = f"timestamps {path}, frame {frame_id} (entry {n})"
        if frame_id in first_entry:
            raise DataError(f"{where}: frame listed twice (also entry {first_entry[frame_id]})")
        first_entry[frame_id] = n
        clouds = item.get("pointclouds") or []
        if not isinstance(clouds, list) or not all(
            isinstance(c, Mapping) and "name" in c and "url" in c for c in clouds
        ):
            raise DataError(f"{where}: pointclouds is {_short(clouds)}; expected [{{name, url}}]")
        stamp = item.get("timestamp")
        if stamp is None and clouds:
            stamp = clouds[0].get("timestamp")
        timestamp_s = json_number(stamp)
        if timestamp_s is None:
            raise DataError(
                f"{where}: timestamp is {_short(stamp)}; expected a finite number of seconds"
            )
        files = {str(c["name"]): os.path.basename(str(c["url"])) for c in clouds}
        entries.append(FrameEntry(frame_id, timestamp_s, files))
    return sorted(entries, key=lambda e: e.frame_id)


class RawLabels(NamedTuple):
    frame_id: np.ndarray
    track_id: np.ndarray
    box: np.ndarray
    """(B, 7) cx, cy, cz, l, w, h, rot_z in the base frame of the label frame."""


BOX_FIELDS = ("cx", "cy", "cz", "l", "w", "h", "rot_z")
"""The fields of a ``labels_3d`` box; ``l, w, h`` must be ≥ 0, all finite."""
_TRACK_NUMBER = re.compile(r"[0-9]{1,18}")


def read_labels_3d(path: Path) -> RawLabels:
    """Pedestrian boxes of a ``labels_3d/<seq>.json`` (label ids ``pedestrian:<int>``).

    Raises :class:`DataError` naming the file, frame, label and field for a malformed entry, a
    box field that is not a finite number, or a negative size.
    """
    raw = _read_json(path, "labels")
    table = raw.get("labels") if isinstance(raw, Mapping) else None
    if not isinstance(table, Mapping):
        raise DataError(f'labels {path}: expected {{"labels": {{"000000.pcd": [...]}}}}')
    frames: list[int] = []
    tracks: list[int] = []
    boxes: list[list[float]] = []
    for key, labels in table.items():
        frame = frame_index(key)
        if frame is None:
            raise DataError(f"labels {path}: frame key {_short(key)} is not NNNNNN.pcd")
        if not isinstance(labels, list):
            raise DataError(
                f"labels {path}, frame {key}: expected a list of labels, got {_short(labels)}"
            )
        for n, label in enumerate(labels):
            if not isinstance(label, Mapping):
                raise DataError(
                    f"labels {path}, frame {key}, label {n}: expected an object with label_id "
                    f"and box, got {_short(label)}"
                )
            label_id = str(label.get("label_id", ""))
            kind, _, number = label_id.rpartition(":")
            if not kind.lower().startswith("pedestrian"):
                continue
            where = f"labels {path}, frame {key}, label {label_id!r}"
            if not _TRACK_NUMBER.fullmatch(number):
                raise DataError(f"{where}: expected label_id pedestrian:<int>")
            track = int(number)
            box_raw = label.get("box")
            if not isinstance(box_raw, Mapping):
                raise DataError(
                    f"{where}: box is {_short(box_raw)}; expected {{{', '.join(BOX_FIELDS)}}}"
                )
            box = []
            for field in BOX_FIELDS:
                value = json_number(box_raw.get(field))
                if value is None:
                    raise DataError(
                        f"{where}: box field {field} is {_short(box_raw.get(field))}; expected a "
                        "finite number"
                    )
                if field in ("l", "w", "h") and value < 0:
                    raise DataError(f"{where}: box field {field} is {value}; expected >= 0")
                box.append(value)
            frames.append(frame)
            tracks.append(track)
            boxes.append(box)
    return RawLabels(
        np.asarray(frames, dtype=np.int64),
        np.asarray(tracks, dtype=np.int64),
        np.asarray(boxes, dtype=float).reshape(-1, 7),
    )


def _read_json(path: Path, what: str) -> Any:
    try:
        return json.loads(Path(path).read_bytes())
    except FileNotFoundError:
        raise DataError(f"{what} file {path} does not exist") from None
    except OSError as err:
        raise DataError(f"cannot read {what} file {path}: {err.strerror}") from err
    except (ValueError, RecursionError) as err:  # JSONDecodeError, UnicodeDecodeError, depth
        problem = " ".join(str(err).split())[:200] or type(err).__name__
        raise DataError(f"{what} file {path} is not valid JSON: {problem}") from err


def _short(value: object, limit: int = 60) -> str:
    """``repr`` of a JSON value, cut to ``limit`` characters, with its JSON type."""
    kind = {dict: "object", list: "list", str: "string", type(None): "null", bool: "bool"}.get(
        type(value), "number" if isinstance(value, int | float) else type(value).__name__
    )
    text = repr(value)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{text} ({kind})"


def _interp_extrapolate(x_known: np.ndarray, y_known: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation that extends the end segments' slopes beyond the known range."""
    if len(x_known) == 1:
        return np.full(len(x), float(y_known[0]))
    y = np.interp(x, x_known, y_known)
    lo, hi = x < x_known[0], x > x_known[-1]
    slope_lo = (y_known[1] - y_known[0]) / (x_known[1] - x_known[0])
    slope_hi = (y_known[-1] - y_known[-2]) / (x_known[-1] - x_known[-2])
    y[lo] = y_known[0] + slope_lo * (x[lo] - x_known[0])
    y[hi] = y_known[-1] + slope_hi * (x[hi] - x_known[-1])
    return np.asarray(y)


# --------------------------------------------------------------------------- the sequence


class JrdbSequence(Sequence):
    """One JRDB-format sequence (use :func:`load_sequence`)."""

    def __init__(
        self,
        split_root: Path,
        name: str,
        odometry: Path | None = None,
        odometry_topic: str = DEFAULT_ODOMETRY_TOPIC,
        motion: MotionConfig | None = None,
    ) -> None:
        super().__init__(motion)
        self.name = name
        self.dataset = "jrdb"
        self.split_root = Path(split_root)
        self.warnings = []
        self.calibration, calib_warnings = read_calibration(self.split_root)
        self.warnings += calib_warnings
        self._base_T_lidar = {k: v.base_T_lidar() for k, v in self.calibration.items()}
        self.frames_pc_file = frames_pc_path(self.split_root, name)
        entries = read_frames_pc(self.frames_pc_file)
        if not entries:
            raise DataError(f"timestamps {self.frames_pc_file} lists no frames")
        self._listed_ids = np.array([e.frame_id for e in entries], dtype=np.int64)
        self._listed_times = np.array([e.timestamp_s for e in entries])
        self.odometry_file = self._odometry_source(odometry)
        times = {e.frame_id: e.timestamp_s for e in entries}
        if self.odometry_file.suffix == ".bag":
            self._odometry = read_rosbag_odometry(self.odometry_file, times, odometry_topic)
        else:
            self._odometry = read_hst_odometry(self.odometry_file)
        if not self._odometry:
            raise DataError(f"odometry {self.odometry_file} holds no pose for sequence {name}")

        kept: list[FrameEntry] = []
        self._cloud_files: list[dict[str, Path]] = []
        for e in entries:
            files = {
                lidar: self.split_root
                / "pointclouds"
                / lidar
                / name
                / e.files.get(lidar, f"{e.frame_id:06d}.pcd")
                for lidar in LIDARS
            }
            missing = [str(p) for p in files.values() if not p.is_file()]
            if missing:
                self.warnings.append(f"frame {e.frame_id}: cloud {missing[0]} missing; skipped")
                continue
            if e.frame_id not in self._odometry:
                self.warnings.append(
                    f"frame {e.frame_id}: no odometry in {self.odometry_file}; skipped"
                )
                continue
            kept.append(e)
            self._cloud_files.append(files)
        self.frame_ids = np.array([e.frame_id for e in kept], dtype=np.int64)
        self.timestamps_s = np.array([e.timestamp_s for e in kept], dtype=float)
        self.world_T_base = (
            np.stack([self._odometry[e.frame_id] for e in kept]) if kept else np.zeros((0, 4, 4))
        )
        self.labels_file = labels_3d_path(self.split_root, name)
        self._boxes: Boxes | None = None

    def _odometry_source(self, explicit: Path | None) -> Path:
        if explicit is not None:
            if not Path(explicit).is_file():
                raise DataError(f"odometry file {explicit} does not exist")
            return Path(explicit)
        for candidate in (
            odometry_path(self.split_root, self.name),
            rosbag_path(self.split_root, self.name),
        ):
            if candidate.is_file():
                return candidate
        raise DataError(
            f"no odometry for sequence {self.name}: expected "
            f"{odometry_path(self.split_root, self.name)} (HST JSON) or "
            f"{rosbag_path(self.split_root, self.name)}"
        )

    def frame_times(self, frame_ids: np.ndarray) -> np.ndarray:
        """Times ``(F,)`` of any frame indices, interpolated over the listed frames' ids."""
        return np.asarray(self._listed_times[0] + self._frame_offsets(frame_ids))

    def _frame_offsets(self, frame_ids: np.ndarray) -> np.ndarray:
        # Relative to the first listed frame: epoch seconds in float64 resolve only ~0.2 µs.
        return _interp_extrapolate(
            self._listed_ids.astype(float),
            self._listed_times - self._listed_times[0],
            np.asarray(frame_ids, dtype=float),
        )

    def frame_poses(self, frame_ids: np.ndarray) -> np.ndarray:
        """``world_T_base (F, 4, 4)`` at any frame indices (odometry, else SE(2)-interpolated)."""
        ids = np.asarray(frame_ids, dtype=np.int64)
        known = np.array(sorted(self._odometry), dtype=np.int64)
        known_poses = np.stack([self._odometry[int(k)] for k in known])
        out = interpolate_poses(self._frame_offsets(known), known_poses, self._frame_offsets(ids))
        exact = np.flatnonzero(np.isin(ids, known))
        for j in exact:
            out[j] = self._odometry[int(ids[j])]
        return out

    def read_scan(self, i: int) -> Scan:
        clouds = []
        dropped = 0
        for lidar, path in self._cloud_files[i].items():
            try:
                cloud = read_pcd(path)
            except DataError as err:
                raise DataError(f"frame {int(self.frame_ids[i])}: {err}") from err
            dropped += cloud.num_dropped
            pts = cloud.points.copy()
            pts[:, :3] = transform_points(self._base_T_lidar[lidar], pts[:, :3])
            clouds.append(pts)
        return Scan(np.concatenate(clouds).astype(np.float32), dropped)

    def boxes(self) -> Boxes:
        if self._boxes is None:
            self._boxes = self._load_boxes()
        return self._boxes

    def _load_boxes(self) -> Boxes:
        if not self.labels_file.is_file():
            self.warnings.append(f"labels {self.labels_file} missing (expected for JRDB test)")
            return Boxes.empty()
        raw = read_labels_3d(self.labels_file)
        far = implausible_boxes(raw.box[:, :2], raw.box[:, 3], raw.box[:, 4])
        if far.any():
            first = int(np.flatnonzero(far)[0])
            box = ", ".join(f"{v:.6g}" for v in raw.box[first, [0, 1, 3, 4]])
            where = f"frame {int(raw.frame_id[first])}, pedestrian:{int(raw.track_id[first])}"
            self.warnings.append(
                left_out_boxes_warning(
                    str(self.labels_file), int(far.sum()), f"{where}, cx, cy, l, w = {box}"
                )
            )
            raw = RawLabels(raw.frame_id[~far], raw.track_id[~far], raw.box[~far])
        if len(raw.frame_id) == 0:
            return Boxes.empty()
        frames, inverse = np.unique(raw.frame_id, return_inverse=True)
        poses = self.frame_poses(frames)[inverse]  # (B, 4, 4)
        centre = transform_points(poses, raw.box[:, None, :3])[:, 0, :]
        return Boxes(
            t_s=self.frame_times(frames)[inverse],
            frame_id=raw.frame_id,
            track_id=raw.track_id,
            xy_world=centre[:, :2],
            yaw_world=wrap_angle(raw.box[:, 6] + yaw_from_pose(poses)),
            length_m=raw.box[:, 3],
            width_m=raw.box[:, 4],
            bottom_z_base=raw.box[:, 2] - raw.box[:, 5] / 2,
        )

    def source_files(self) -> list[Path]:
        files = [self.frames_pc_file, self.odometry_file, calibration_path(self.split_root)]
        if self.labels_file.is_file():
            files.append(self.labels_file)
        for f in self._cloud_files:
            files.extend(f.values())
        return [p for p in files if p.is_file()]


def load_sequence(
    root: str | os.PathLike[str],
    name: str,
    *,
    odometry: str | os.PathLike[str] | None = None,
    odometry_topic: str = DEFAULT_ODOMETRY_TOPIC,
    motion: MotionConfig | None = None,
) -> JrdbSequence:
    """Load a JRDB-format sequence.

    ``root`` is a dataset folder holding split roots (``train_dataset_with_activity``,
    ``train_dataset``, ``test_dataset_without_labels``, ``test_dataset``) or a split root.
    ``odometry`` overrides the odometry source (an HST JSON or a ``.bag``); otherwise
    ``odometry/<seq>.json`` is used, else ``rosbags/<seq>.bag`` (topic ``odometry_topic``).
    """
    split_root = find_split_root(Path(root), name)
    return JrdbSequence(
        split_root,
        name,
        odometry=Path(odometry) if odometry is not None else None,
        odometry_topic=odometry_topic,
        motion=motion,
    )
