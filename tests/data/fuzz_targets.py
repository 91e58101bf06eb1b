"""Fuzz targets of the dataset readers, shared by ``test_fuzz_readers.py`` and
``benchmarks/fuzz_readers.py``.

Each :class:`Target` writes one generated file and reads it with one reader. The property is
the same for all: the reader returns a valid result (checked by the target's ``check``) or
raises an :class:`~egonemo.errors.EgonemoError` whose one-line message names the file; any
other exception, a ``MemoryError`` or a run past the deadline is a failure.

The inputs come in three kinds per reader: arbitrary bytes; documents of the right shape whose
leaves are any JSON value, NaN, infinities, huge numbers or near-miss strings; and valid files
with bytes flipped, cut or inserted (for the PCD encodings).
"""

from __future__ import annotations

import io
import json
import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from egonemo.data.cliff import NEMO_COLUMNS, CliffMap, load_cliff_map
from egonemo.data.frequency import footprint_histogram, implausible_boxes
from egonemo.data.jrdb import (
    BOX_FIELDS,
    FrameEntry,
    RawLabels,
    read_calibration,
    read_frames_pc,
    read_labels_3d,
)
from egonemo.data.motion import MOTION_SAMPLE_DTYPE
from egonemo.data.odometry import read_hst_odometry
from egonemo.data.pcd import PcdCloud, read_pcd
from egonemo.data.sequence import Boxes
from egonemo.data.trajectories import load_trajectory_csv
from egonemo.errors import EgonemoError
from egonemo.jrdb_format import LIDARS, LidarCalibration

# --------------------------------------------------------------------------- profiles

settings.register_profile(
    "ci",
    max_examples=50,
    deadline=timedelta(seconds=5),
    derandomize=True,  # the same inputs every run: a red test is a real regression
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "long",
    max_examples=5000,
    deadline=timedelta(seconds=10),
    database=None,
    suppress_health_check=list(HealthCheck),
)


def profile() -> settings:
    """The profile named by ``HYPOTHESIS_PROFILE`` (``ci`` when unset or unknown)."""
    try:
        return settings.get_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
    except InvalidArgument:
        return settings.get_profile("ci")


# --------------------------------------------------------------------------- leaves

_NEAR_MISS = [
    "",
    " ",
    "nan",
    "NaN",
    "inf",
    "-Infinity",
    "1e400",
    "-1e400",
    "1_0",
    "0x10",
    "١٢",
    "²",
    "000001",
    "000001.pcd",
    "-1",
    "1.5",
    "1e3",
    "99999999999",
    "pedestrian:1",
    "\x00",
]
json_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**80), max_value=2**80),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(_NEAR_MISS),
    st.text(max_size=12),
)
json_values = st.recursive(
    json_scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
numberish = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-50, max_value=50),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from(_NEAR_MISS),
    json_values,
)
frame_keys = st.one_of(
    st.integers(min_value=0, max_value=10**11).map(lambda i: f"{i:06d}.pcd"),
    st.integers(min_value=0, max_value=99).map(lambda i: f"{i:06d}"),
    st.sampled_from(_NEAR_MISS),
    st.text(max_size=10),
)


def _json_bytes(value: Any) -> bytes:
    return json.dumps(value).encode()


def _json_inputs(
    shaped: st.SearchStrategy[Any], valid: st.SearchStrategy[Any]
) -> dict[str, st.SearchStrategy[bytes]]:
    """The input kinds of a JSON reader: bytes, any JSON value, documents of the right shape
    with any leaves, and valid documents with a few leaves replaced."""
    return {
        "bytes": st.binary(max_size=300),
        "any_value": json_values.map(_json_bytes),
        "shaped": shaped.map(_json_bytes),
        "perturbed": perturbed(valid).map(_json_bytes),
    }


def _mutated(data: bytes, edits: list[tuple[int, int, bytes]]) -> bytes:
    """``data`` with each edit (position, bytes to cut, bytes to insert) applied in turn."""
    out = bytearray(data)
    for position, cut, insert in edits:
        at = position % (len(out) + 1)
        out[at : at + cut] = insert
    return bytes(out)


edits = st.lists(
    st.tuples(st.integers(0, 10**6), st.integers(0, 40), st.binary(max_size=8)),
    min_size=1,
    max_size=4,
)


@st.composite
def perturbed(draw: st.DrawFn, valid: st.SearchStrategy[Any]) -> Any:
    """A valid document with up to three leaves replaced by any value, or keys deleted."""
    doc = draw(valid)
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 3]))):
        doc = _replace_somewhere(draw, doc)
    return doc


def _replace_somewhere(draw: st.DrawFn, node: Any) -> Any:
    if isinstance(node, dict) and node:
        key = draw(st.sampled_from(sorted(node)))
        out = dict(node)
        if draw(st.integers(0, 4)) == 0:
            del out[key]
        else:
            out[key] = _replace_somewhere(draw, node[key])
        return out
    if isinstance(node, list) and node and draw(st.integers(0, 5)) > 0:
        i = draw(st.integers(0, len(node) - 1))
        return [*node[:i], _replace_somewhere(draw, node[i]), *node[i + 1 :]]
    return draw(numberish)


# --------------------------------------------------------------------------- targets


@dataclass(frozen=True)
class Target:
    """One reader and the files it is fed."""

    name: str
    filename: str
    """Where the generated bytes are written, relative to a fresh folder."""
    inputs: dict[str, st.SearchStrategy[bytes]]
    """The kinds of input, each fuzzed on its own (so that each gets its share of examples)."""
    read: Callable[[Path], Any]
    check: Callable[[Any], None]
    """Asserts that a result the reader returned is valid."""


def run_target(target: Target, data: bytes, folder: Path) -> str:
    """Write ``data``, read it; ``"ok"`` or ``"error"``. Anything else escapes: a failure."""
    path = folder / target.filename
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # dropped CLiFF components warn; that is allowed
            result = target.read(path)
    except EgonemoError as err:
        message = str(err)
        assert str(path) in message, f"error does not name the file {path}: {message}"
        assert "\n" not in message, f"error is not one line: {message!r}"
        return "error"
    target.check(result)
    return "ok"


# PCD ---------------------------------------------------------------------------


def _pcd_bytes(points: np.ndarray, encoding: str) -> bytes:
    from pypcd4 import Encoding, PointCloud  # type: ignore[attr-defined]

    buffer = io.BytesIO()
    PointCloud.from_xyzi_points(points.astype(np.float32)).save(buffer, encoding=Encoding(encoding))
    return buffer.getvalue()


_pcd_points = st.integers(0, 30).flatmap(
    lambda n: st.lists(
        st.floats(allow_nan=True, allow_infinity=True, width=32) | st.floats(-30, 30, width=32),
        min_size=4 * n,
        max_size=4 * n,
    ).map(lambda v: np.asarray(v, dtype=np.float32).reshape(-1, 4))
)
_pcd_valid = st.builds(
    _pcd_bytes, _pcd_points, st.sampled_from(["ascii", "binary", "binary_compressed"])
)
_header_numbers = st.one_of(
    st.integers(0, 8), st.integers(-3, 2**33), st.sampled_from(["x", "1.5", "", "1e9"])
)


@st.composite
def _pcd_headers(draw: st.DrawFn) -> bytes:
    """A PCD header of random, often inconsistent, lines followed by a random body."""
    names = draw(
        st.lists(st.sampled_from(["x", "y", "z", "intensity", "ring", "_", "x"]), max_size=6)
    )
    n = len(names)
    lines = {
        "VERSION": draw(st.sampled_from(["0.7", ".7", "0.5"])),
        "FIELDS": " ".join(names),
        "SIZE": " ".join(
            str(draw(st.sampled_from([4, 4, 8, 1, 2, 0, 3, 2**31])))
            for _ in range(draw(st.sampled_from([n, n, n + 1, max(n - 1, 0)])))
        ),
        "TYPE": " ".join(draw(st.sampled_from(["F", "F", "U", "I", "X"])) for _ in range(n)),
        "COUNT": " ".join(str(draw(st.sampled_from([1, 1, 1, 2, 0, 10**9]))) for _ in range(n)),
        "WIDTH": str(draw(_header_numbers)),
        "HEIGHT": "1",
        "VIEWPOINT": "0 0 0 1 0 0 0",
        "POINTS": str(draw(_header_numbers)),
        "DATA": draw(
            st.sampled_from(["ascii", "binary", "binary_compressed", "binaryscompressed", "xml"])
        ),
    }
    keep = draw(st.lists(st.sampled_from(list(lines)), unique=True, min_size=5, max_size=10))
    order = [k for k in lines if k in keep]
    header = "".join(f"{k} {lines[k]}\n" for k in order)
    body = draw(
        st.binary(max_size=300)
        | st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=40).map(
            lambda v: "\n".join(
                " ".join(map(str, v[i : i + 4])) for i in range(0, len(v), 4)
            ).encode()
        )
    )
    return header.encode() + body


_PCD_TYPES = [("F", 4), ("F", 8), ("U", 1), ("U", 2), ("I", 4), ("I", 8), ("U", 8)]


@st.composite
def _pcd_typed(draw: st.DrawFn) -> bytes:
    """A consistent header (fields in any order, any PCD type) with a body of about the right
    length: exercises the conversion of every type and the size checks."""
    names = draw(st.permutations(["x", "y", "z", *draw(st.sampled_from([[], ["intensity"]]))]))
    names += draw(st.sampled_from([[], ["ring"], ["t", "ring"]]))
    types = [draw(st.sampled_from(_PCD_TYPES)) for _ in names]
    points = draw(st.integers(0, 12))
    encoding = draw(st.sampled_from(["ascii", "binary", "binary_compressed"]))
    header = (
        f"VERSION 0.7\nFIELDS {' '.join(names)}\nSIZE {' '.join(str(n) for _, n in types)}\n"
        f"TYPE {' '.join(t for t, _ in types)}\nCOUNT {' '.join('1' for _ in names)}\n"
        f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {encoding}\n"
    )
    itemsize = sum(n for _, n in types)
    if encoding == "ascii":
        cells = st.one_of(st.integers(-300, 300).map(str), st.floats(-1e40, 1e40).map(repr))
        cells |= st.sampled_from(["nan", "inf", "x", ""])
        rows = st.lists(
            st.lists(cells, min_size=len(names), max_size=len(names)).map(" ".join),
            min_size=max(points - 1, 0),
            max_size=points + 1,
        )
        body = "\n".join(draw(rows)).encode() + b"\n"
    else:
        length = max(points * itemsize + draw(st.sampled_from([0, 0, 0, -1, 3])), 0)
        body = draw(st.binary(min_size=length, max_size=length))
        if encoding == "binary_compressed":
            import lzf

            packed = lzf.compress(body, len(body) + 64) if body else b""
            sizes = (len(packed), len(body) + draw(st.sampled_from([0, 0, 0, 1])))
            body = b"".join(v.to_bytes(4, "little") for v in sizes) + packed
    return header.encode() + body


def _check_pcd(cloud: PcdCloud) -> None:
    assert cloud.points.dtype == np.float32 and cloud.points.ndim == 2
    assert cloud.points.shape[1] == 4 and len(cloud.points) >= 1
    assert np.isfinite(cloud.points).all() and cloud.num_dropped >= 0


PCD = Target(
    "pcd",
    "000000.pcd",
    {
        "bytes": st.binary(max_size=600),
        "valid": _pcd_valid,
        "mutated": st.builds(_mutated, _pcd_valid, edits),
        "headers": _pcd_headers(),
        "typed": _pcd_typed(),
    },
    read_pcd,
    _check_pcd,
)

# labels_3d ------------------------------------------------------------------------

_label_ids = st.one_of(
    st.integers(0, 10**12).map(lambda i: f"pedestrian:{i}"),
    st.text(max_size=12).map(lambda t: "pedestrian:" + t),
    st.sampled_from(["car:1", "Pedestrian:2", "pedestrian", "pedestrian:-1", "pedestrian:1_0"]),
    json_values,
)
_boxes = st.fixed_dictionaries({}, optional=dict.fromkeys(BOX_FIELDS, numberish)) | json_values
_good_boxes = st.fixed_dictionaries({k: st.floats(-1e6, 1e6) | st.floats(0, 3) for k in BOX_FIELDS})
_labels = st.one_of(
    st.fixed_dictionaries({"label_id": _label_ids, "box": _boxes | _good_boxes}),
    st.fixed_dictionaries(
        {"label_id": st.integers(0, 99).map(lambda i: f"pedestrian:{i}"), "box": _good_boxes}
    ),
    json_values,
)
_valid_labels_docs = st.fixed_dictionaries(
    {
        "labels": st.dictionaries(
            st.integers(0, 999).map(lambda i: f"{i:06d}.pcd"),
            st.lists(
                st.fixed_dictionaries(
                    {
                        "label_id": st.integers(0, 99).map(lambda i: f"pedestrian:{i}"),
                        "box": st.fixed_dictionaries(
                            {
                                k: st.floats(-20, 20) if k[0] in "cr" else st.floats(0, 2)
                                for k in BOX_FIELDS
                            }
                        ),
                    }
                ),
                max_size=3,
            ),
            max_size=3,
        )
    }
)
_labels_docs = st.fixed_dictionaries(
    {"labels": st.dictionaries(frame_keys, st.lists(_labels, max_size=4) | json_values, max_size=4)}
)


def _check_labels(raw: RawLabels) -> None:
    b = len(raw.frame_id)
    assert raw.box.shape == (b, 7) and raw.track_id.shape == (b,)
    assert np.isfinite(raw.box).all() and (raw.box[:, 3:6] >= 0).all()
    assert (raw.frame_id >= 0).all() and (raw.track_id >= 0).all()
    # What the sequence does next: leave out far or huge boxes, then rasterise the rest.
    keep = ~implausible_boxes(raw.box[:, :2], raw.box[:, 3], raw.box[:, 4])
    box = raw.box[keep]
    if len(box):
        hist = footprint_histogram(
            Boxes(
                t_s=np.zeros(len(box)),
                frame_id=raw.frame_id[keep],
                track_id=raw.track_id[keep],
                xy_world=box[:, :2],
                yaw_world=box[:, 6],
                length_m=box[:, 3],
                width_m=box[:, 4],
                bottom_z_base=box[:, 2] - box[:, 5] / 2,
            )
        )
        assert hist.values.sum() >= len(box)


LABELS = Target(
    "labels_3d",
    "labels_3d/seq.json",
    _json_inputs(_labels_docs, _valid_labels_docs),
    read_labels_3d,
    _check_labels,
)

# frames_pc --------------------------------------------------------------------------

_clouds = st.lists(
    st.fixed_dictionaries(
        {},
        optional={
            "name": st.sampled_from(LIDARS) | json_values,
            "url": st.sampled_from(["/a/b/000001.pcd", ""]) | json_values,
            "timestamp": numberish,
        },
    ),
    max_size=2,
)
_frames = st.one_of(
    st.fixed_dictionaries(
        {},
        optional={
            "frame_id": st.integers(-5, 10**10) | frame_keys | json_values,
            "timestamp": numberish,
            "pointclouds": _clouds | json_values,
        },
    ),
    st.fixed_dictionaries(
        {
            "frame_id": st.integers(0, 20),
            "timestamp": st.floats(1.5e9, 1.6e9),
            "pointclouds": st.just([{"name": "upper_velodyne", "url": "/x/000001.pcd"}]),
        }
    ),
    json_values,
)
_valid_frames_docs = st.lists(st.integers(0, 99), unique=True, max_size=4).flatmap(
    lambda ids: st.fixed_dictionaries(
        {
            "data": st.tuples(
                *(
                    st.fixed_dictionaries(
                        {
                            "frame_id": st.sampled_from([i, f"{i:06d}"]),
                            "timestamp": st.floats(1.5e9, 1.6e9),
                            "pointclouds": st.just(
                                [
                                    {
                                        "name": lidar,
                                        "url": f"/x/{lidar}/{i:06d}.pcd",
                                        "timestamp": 1.5e9,
                                    }
                                    for lidar in LIDARS
                                ]
                            ),
                        }
                    )
                    for i in ids
                )
            ).map(list)
        }
    )
)
_frames_docs = st.fixed_dictionaries({"data": st.lists(_frames, max_size=5) | json_values})


def _check_frames(entries: list[FrameEntry]) -> None:
    ids = [e.frame_id for e in entries]
    assert ids == sorted(set(ids)) and all(i >= 0 for i in ids)
    assert all(math.isfinite(e.timestamp_s) for e in entries)
    assert all(
        isinstance(k, str) and isinstance(v, str) for e in entries for k, v in e.files.items()
    )


FRAMES_PC = Target(
    "frames_pc",
    "timestamps/seq/frames_pc.json",
    _json_inputs(_frames_docs, _valid_frames_docs),
    read_frames_pc,
    _check_frames,
)

# odometry ---------------------------------------------------------------------------

_xyz = st.fixed_dictionaries({}, optional=dict.fromkeys("xyz", numberish)) | json_values
_xyzw = st.fixed_dictionaries({}, optional=dict.fromkeys("xyzw", numberish)) | json_values
_good_xyzw = st.fixed_dictionaries(dict.fromkeys("xyzw", st.floats(-1, 1)))
_valid_odometry_docs = st.fixed_dictionaries(
    {
        "odometry": st.dictionaries(
            st.integers(0, 999).map(lambda i: f"{i:06d}.pcd"),
            st.fixed_dictionaries(
                {
                    "position": st.fixed_dictionaries(dict.fromkeys("xyz", st.floats(-1e3, 1e3))),
                    "orientation": st.fixed_dictionaries(
                        {
                            "x": st.just(0.0),
                            "y": st.just(0.0),
                            "z": st.floats(-1, 1),
                            "w": st.floats(0.1, 1),
                        }
                    ),
                }
            ),
            max_size=3,
        )
    }
)
_odometry_docs = st.fixed_dictionaries(
    {
        "odometry": st.dictionaries(
            frame_keys,
            st.fixed_dictionaries({"position": _xyz, "orientation": _xyzw | _good_xyzw})
            | json_values,
            max_size=4,
        )
    }
)


def _check_odometry(poses: dict[int, np.ndarray]) -> None:
    for frame, pose in poses.items():
        assert isinstance(frame, int) and frame >= 0
        assert pose.shape == (4, 4) and np.isfinite(pose).all()
        rot = pose[:3, :3]
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-6)


ODOMETRY = Target(
    "odometry",
    "odometry/seq.json",
    _json_inputs(_odometry_docs, _valid_odometry_docs),
    read_hst_odometry,
    _check_odometry,
)

# calibration ------------------------------------------------------------------------

_triples = st.one_of(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    st.lists(numberish, max_size=4),
    json_values,
)
_calibration_docs = st.fixed_dictionaries(
    {
        "calibrated": st.fixed_dictionaries(
            {},
            optional={
                key: st.fixed_dictionaries(
                    {}, optional={"translation": _triples, "rotation": _triples}
                )
                | json_values
                for key in ("lidar_upper_to_rgb", "lidar_lower_to_rgb")
            },
        )
        | json_values
    }
)


_valid_calibration_docs = st.fixed_dictionaries(
    {
        "calibrated": st.fixed_dictionaries(
            {
                key: st.fixed_dictionaries(
                    {
                        "translation": st.lists(st.floats(-1, 1), min_size=3, max_size=3),
                        "rotation": st.lists(st.floats(-4, 4), min_size=3, max_size=3),
                    }
                )
                for key in ("lidar_upper_to_rgb", "lidar_lower_to_rgb")
            }
        ),
        "frames": st.just({"global": "base_link"}),
    }
)


def _yaml_bytes(value: Any) -> bytes:
    return yaml.safe_dump(value, allow_unicode=True).encode()


def _check_calibration(result: tuple[dict[str, LidarCalibration], list[str]]) -> None:
    calib, _ = result
    assert set(calib) == set(LIDARS)
    for c in calib.values():
        assert np.isfinite(c.base_T_lidar()).all()


CALIBRATION = Target(
    "calibration",
    "calibration/defaults.yaml",
    {
        "bytes": st.binary(max_size=300),
        "text": st.text(max_size=200).map(str.encode),
        "any_value": json_values.map(_yaml_bytes),
        "shaped": _calibration_docs.map(_yaml_bytes),
        "perturbed": perturbed(_valid_calibration_docs).map(_yaml_bytes),
    },
    lambda path: read_calibration(path.parent.parent),
    _check_calibration,
)

# CSV files --------------------------------------------------------------------------

_cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-5, 5).map(lambda v: f"{v:.3g}"),
    st.floats(0.01, 2).map(lambda v: f"{v:.3g}"),
    st.integers(-(2**70), 2**70).map(str),
    st.sampled_from([*_NEAR_MISS, "#", '"1"', "1 2", "-0"]),
    st.text(alphabet="0123456789.-+eE ,x#", max_size=6),
)


def _csv_text(header: str, rows: list[list[str]], newline: str) -> bytes:
    lines = ([header] if header else []) + [",".join(r) for r in rows]
    return (newline.join(lines) + newline).encode()


def _csv_files(headers: list[str], good_columns: int) -> dict[str, st.SearchStrategy[bytes]]:
    plausible = st.lists(
        st.floats(0.05, 2).map(lambda v: f"{v:.3g}"), min_size=good_columns, max_size=good_columns
    )
    extreme = st.lists(
        st.floats(allow_nan=False, allow_infinity=False).map(repr)
        | st.sampled_from(["1e300", "-1e300", "1e-300", "1e-20", "1e20", "5e-324", "0", "1"]),
        min_size=good_columns,
        max_size=good_columns,
    )
    rows = st.lists(st.lists(_cells, max_size=12) | plausible | extreme, max_size=6)
    text = st.builds(
        _csv_text, st.sampled_from(headers), rows, st.sampled_from(["\n", "\r\n", "\r"])
    )
    return {
        "bytes": st.binary(max_size=300),
        "rows": text,
        "mutated": st.builds(_mutated, text, edits),
    }


def _check_cliff(cliff: CliffMap) -> None:
    assert len(cliff) >= 1 and np.isfinite(cliff.locations_xy).all()
    xy = cliff.locations_xy[:5]
    lp = cliff.log_prob(xy, np.full(len(xy), 1.0), np.full(len(xy), 0.5))
    assert not np.isnan(lp).any(), f"NaN log density at {xy.tolist()}"
    arrays = cliff.query(xy).to_numpy()
    assert np.isfinite(arrays.weights).all()


CLIFF = Target(
    "cliff_csv",
    "cliff.csv",
    _csv_files(
        [
            "",
            "x,y,theta,rho,c_tt,c_tr,c_rt,c_rr,w,motion_ratio,observation_ratio",
            ",".join(NEMO_COLUMNS),
            ",".join(reversed(NEMO_COLUMNS)),
            "x,y,mean_speed",
        ],
        9,
    ),
    load_cliff_map,
    _check_cliff,
)


def _check_trajectories(samples: np.ndarray) -> None:
    assert samples.dtype == MOTION_SAMPLE_DTYPE and len(samples) >= 1
    for name in ("t_s", "x", "y", "speed_mps", "heading_rad"):
        assert np.isfinite(samples[name]).all()
    assert (samples["track_id"] >= 0).all()
    assert ((samples["heading_rad"] >= 0) & (samples["heading_rad"] < 2 * math.pi)).all()


TRAJECTORIES_THOR = Target(
    "trajectory_csv_thor",
    "thor.csv",
    _csv_files(["", "time,person_id,x,y,speed,motion_angle"], 6),
    lambda path: load_trajectory_csv(path, unit="mm", layout="thor"),
    _check_trajectories,
)
TRAJECTORIES_ATC = Target(
    "trajectory_csv_atc_raw",
    "atc.csv",
    _csv_files(["", "time,id,x,y,z,v,a,f"], 8),
    lambda path: load_trajectory_csv(path, unit="m", layout="atc_raw"),
    _check_trajectories,
)

TARGETS = [
    PCD,
    LABELS,
    FRAMES_PC,
    ODOMETRY,
    CALIBRATION,
    CLIFF,
    TRAJECTORIES_THOR,
    TRAJECTORIES_ATC,
]
