"""SiT (SPALaboratory/SiT-Dataset) scenes on disk.

A scene ``<root>/<Place>/<Place>_<n>/`` holds ``velo/concat/data/<i>.pcd`` (the two VLP-16
sweeps merged, in the LiDAR frame, which serves as the base frame here),
``ego_trajectory/<i>.txt`` (16 comma-separated numbers: the row-major 4 × 4 LiDAR→global pose)
and ``label_3d/<i>.txt`` (one object per line, ``Class Class:<id> h l w x y z yaw``, in the
global frame). Frame files are plain integers, sorted numerically (``10`` after ``9``).

The frame interval is not settled: a public converter hard-codes 0.2 s (5 Hz) while scenes hold
200 frames, so it is a parameter (``frame_interval_s``); check it against your download.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from egonemo.data.frequency import implausible_boxes, left_out_boxes_warning
from egonemo.data.motion import MotionConfig
from egonemo.data.pcd import read_pcd
from egonemo.data.sequence import Boxes, Scan, Sequence
from egonemo.errors import DataError
from egonemo.geometry import invert, transform_points

DEFAULT_FRAME_INTERVAL_S = 0.2
"""Unresolved (see the module docstring)."""


def is_pedestrian_class(name: str) -> bool:
    """SiT's pedestrian classes, misspellings included (``Pedestrain_sitting``)."""
    return name.lower().startswith(("pedestrian", "pedestrain"))


def find_scene(root: Path, name: str) -> Path:
    """The folder of scene ``name`` (``Cafeteria_1``) under a SiT root, or the root itself."""
    root = Path(root)
    if (root / "velo").is_dir() and root.name == name:
        return root
    place = name.rsplit("_", 1)[0]
    candidates = [root / place / name]
    if root.is_dir():  # spelling differs between releases (Cafe_street / Cafe_Street)
        candidates += [p / name for p in root.iterdir() if p.name.lower() == place.lower()]
    for scene in candidates:
        if (scene / "velo").is_dir():
            return scene
    raise DataError(f"SiT scene {name!r} not found (looked for {candidates[0]}/velo)")


def sit_scene_names(root: Path) -> list[str]:
    """Scene names under a SiT root (folders ``<Place>/<Place>_<n>/velo/concat/data``)."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(
        scene.name
        for place in root.iterdir()
        if place.is_dir()
        for scene in place.iterdir()
        if (scene / "velo" / "concat" / "data").is_dir()
    )


def _numeric_stems(folder: Path, suffix: str) -> dict[int, Path]:
    out: dict[int, Path] = {}
    if folder.is_dir():
        for p in folder.iterdir():
            if p.suffix == suffix and p.stem.isdigit():
                out[int(p.stem)] = p
    return dict(sorted(out.items()))


def read_ego_pose(path: Path) -> np.ndarray:
    """The 4 × 4 LiDAR→global pose of an ``ego_trajectory/<i>.txt``."""
    try:
        values = [float(v) for v in path.read_text().replace(",", " ").split()]
    except (OSError, ValueError) as err:
        raise DataError(f"ego pose {path}: expected 16 numbers ({err})") from err
    if len(values) != 16:
        raise DataError(f"ego pose {path}: expected 16 numbers (row-major 4x4), got {len(values)}")
    pose = np.asarray(values).reshape(4, 4)
    if not np.isfinite(pose).all():
        raise DataError(f"ego pose {path}: holds NaN or infinite values; expected 16 numbers")
    if not np.allclose(pose[3], [0, 0, 0, 1], atol=1e-6):
        raise DataError(f"ego pose {path}: last row is {pose[3].tolist()}, expected [0, 0, 0, 1]")
    return pose


class SitSequence(Sequence):
    """One SiT scene (use :func:`load_sit_sequence`)."""

    def __init__(
        self,
        scene_dir: Path,
        frame_interval_s: float = DEFAULT_FRAME_INTERVAL_S,
        motion: MotionConfig | None = None,
    ) -> None:
        super().__init__(motion)
        self.scene_dir = Path(scene_dir)
        self.name = self.scene_dir.name
        self.dataset = "sit"
        self.frame_interval_s = frame_interval_s
        self.warnings = []
        clouds = _numeric_stems(self.scene_dir / "velo" / "concat" / "data", ".pcd")
        self._pose_files = _numeric_stems(self.scene_dir / "ego_trajectory", ".txt")
        self._label_files = _numeric_stems(self.scene_dir / "label_3d", ".txt")
        self._poses = {}
        for i, path in self._pose_files.items():
            try:
                self._poses[i] = read_ego_pose(path)
            except DataError as err:
                self.warnings.append(f"frame {i}: {err}")
        kept = []
        for i in clouds:
            if i not in self._poses:
                pose_file = self.scene_dir / "ego_trajectory" / f"{i}.txt"
                self.warnings.append(f"frame {i}: no usable pose {pose_file}; skipped")
                continue
            if i not in self._label_files:
                label_file = self.scene_dir / "label_3d" / f"{i}.txt"
                self.warnings.append(f"frame {i}: label file {label_file} missing")
            kept.append(i)
        self._cloud_files = [clouds[i] for i in kept]
        self.frame_ids = np.asarray(kept, dtype=np.int64)
        self.timestamps_s = self.frame_ids * frame_interval_s
        self.world_T_base = (
            np.stack([self._poses[i] for i in kept]) if kept else np.zeros((0, 4, 4))
        )
        self._boxes: Boxes | None = None

    def read_scan(self, i: int) -> Scan:
        try:
            cloud = read_pcd(self._cloud_files[i])
        except DataError as err:
            raise DataError(f"frame {int(self.frame_ids[i])}: {err}") from err
        return Scan(cloud.points, cloud.num_dropped)

    def boxes(self) -> Boxes:
        if self._boxes is None:
            self._boxes = self._load_boxes()
        return self._boxes

    def _load_boxes(self) -> Boxes:
        rows: list[list[float]] = []
        for frame, path in self._label_files.items():
            try:
                lines = path.read_text().splitlines()
            except (OSError, ValueError) as err:  # ValueError: not UTF-8
                raise DataError(f"labels {path}: cannot read the file ({err})") from err
            for n, line in enumerate(lines, start=1):
                tokens = line.split()
                if not tokens or not is_pedestrian_class(tokens[0]):
                    continue
                try:
                    track = int(tokens[1].rpartition(":")[2])
                    h, length, w, x, y, z, yaw = (float(v) for v in tokens[2:9])
                except (IndexError, ValueError) as err:
                    raise DataError(
                        f"labels {path} line {n}: expected 'Class Class:<id> h l w x y z yaw' "
                        f"({err})"
                    ) from err
                values = {"h": h, "l": length, "w": w, "x": x, "y": y, "z": z, "yaw": yaw}
                bad = [k for k, v in values.items() if not math.isfinite(v)]
                bad += [k for k in ("h", "l", "w") if values[k] < 0 and k not in bad]
                if bad or not 0 <= track < 2**62:
                    what = f"field {bad[0]} is {values[bad[0]]}" if bad else f"track id {track}"
                    raise DataError(
                        f"labels {path} line {n}: {what}; expected finite numbers, sizes >= 0 "
                        "and a track id 0 <= id < 2**62"
                    )
                rows.append([frame, track, x, y, z - h / 2, length, w, yaw])
        if not rows:
            return Boxes.empty()
        table = np.asarray(rows)
        table = self._drop_implausible(table)
        if len(table) == 0:
            return Boxes.empty()
        frames = table[:, 0].astype(np.int64)
        bottom = np.full(len(table), np.nan)
        for frame in np.unique(frames):
            pose = self._poses.get(int(frame))
            if pose is not None:
                sel = frames == frame
                bottom[sel] = transform_points(invert(pose), table[sel, 2:5])[:, 2]
        return Boxes(
            t_s=frames * self.frame_interval_s,
            frame_id=frames,
            track_id=table[:, 1].astype(np.int64),
            xy_world=table[:, 2:4],
            yaw_world=table[:, 7],
            length_m=table[:, 5],
            width_m=table[:, 6],
            bottom_z_base=bottom,  # NaN where the frame has no pose
        )

    def _drop_implausible(self, table: np.ndarray) -> np.ndarray:
        """Rows ``(B, 8)`` without boxes far from their frame's sensor or too large (a warning
        says how many). A frame without a pose is measured from the nearest frame's pose (from
        the global origin when no frame has one)."""
        frames = table[:, 0].astype(np.int64)
        known = np.array(sorted(self._poses), dtype=np.int64)
        base_xy = table[:, 2:4].copy()
        for frame in np.unique(frames) if len(known) else []:
            nearest = int(known[np.argmin(np.abs(known - frame))])
            sel = frames == frame
            base_xy[sel] = transform_points(invert(self._poses[nearest]), table[sel, 2:5])[:, :2]
        far = implausible_boxes(base_xy, table[:, 5], table[:, 6])
        if far.any():
            first = int(np.flatnonzero(far)[0])
            where = f"frame {int(frames[first])}, track {int(table[first, 1])}"
            self.warnings.append(
                left_out_boxes_warning(f"of {self.scene_dir}", int(far.sum()), where)
            )
        return np.asarray(table[~far])

    def source_files(self) -> list[Path]:
        return [*self._cloud_files, *self._pose_files.values(), *self._label_files.values()]


def load_sit_sequence(
    root: str | os.PathLike[str],
    name: str,
    *,
    frame_interval_s: float = DEFAULT_FRAME_INTERVAL_S,
    motion: MotionConfig | None = None,
) -> SitSequence:
    """Load a SiT scene ``name`` (``Cafeteria_1``) from a SiT root (or the scene folder)."""
    return SitSequence(find_scene(Path(root), name), frame_interval_s, motion)
