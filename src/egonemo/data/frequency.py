"""The frequency target (paper §3.2.1): where people tend to be, as a score in [0, 1].

Every annotated box of a sequence adds one count to each 0.1 m world-frame cell whose centre
lies inside its footprint (the ``l × w`` rectangle turned by its yaw; a box smaller than a cell
still counts in the cell of its centre). The counts are divided by their standard deviation
over the sequence and clipped to [0, 1]. Which cells enter that standard deviation is not
stated in the paper; here it is the cells with a count (``std_over_occupied``), which does not
depend on how far the histogram's bounding box happens to extend.

Pooling to the BEV grid: each 0.2 m BEV cell of a scan takes the mean of the normalised, clipped
scores at its four 0.1 m sub-cell centres (base-frame offsets ±0.05 m), each looked up in the
world-frame map (nearest cell) through the scan's pose. So normalisation happens before pooling,
and a BEV cell is the mean of the 2 × 2 0.1 m cells it covers when the scan's yaw is a multiple
of 90°.

The raster spans every box of the sequence, so one box far off (a label at 300 km, a pose that
jumps) would make it astronomically large: the readers leave out boxes beyond
:data:`MAX_BOX_RANGE_M` of the sensor or larger than :data:`MAX_BOX_EXTENT_M`
(:func:`implausible_boxes`), and :func:`footprint_histogram` refuses a raster of more than
:data:`MAX_RASTER_CELLS` cells with a :class:`~egonemo.errors.DataError` instead of a
``MemoryError``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from egonemo.data.grid import BEV_CELL_M, FREQUENCY_CELL_M, cell_centres
from egonemo.data.sequence import Boxes
from egonemo.errors import DataError
from egonemo.geometry import transform_points

MAX_BOX_RANGE_M = 100.0
"""Boxes whose centre is farther than this from the sensor of their frame (horizontally) are
left out by the readers: beyond a VLP-16's range, so not a pedestrian the robot saw."""
MAX_BOX_EXTENT_M = 10.0
"""Boxes longer or wider than this are left out by the readers (a pedestrian is < 2 m)."""
MAX_RASTER_CELLS = 50_000_000
"""Most cells of the world raster (5 km² at 0.1 m, 400 MB of counts)."""
_MAX_FOOTPRINT_CELLS = 1_000_000
"""Most cells one box's footprint may cover."""


def left_out_boxes_warning(source: str, count: int, first: str) -> str:
    """The readers' warning for boxes :func:`implausible_boxes` left out of ``source``."""
    return (
        f"labels {source}: left out {count} pedestrian boxes farther than "
        f"{MAX_BOX_RANGE_M:g} m from the sensor or larger than {MAX_BOX_EXTENT_M:g} m "
        f"(first: {first})"
    )


def implausible_boxes(
    centre_base_xy: np.ndarray, length_m: np.ndarray, width_m: np.ndarray
) -> np.ndarray:
    """``(B,)`` bool: boxes the readers leave out, from their centres ``(B, 2)`` in the base
    frame of their frame and their sizes ``(B,)``: farther than :data:`MAX_BOX_RANGE_M` from
    the sensor, larger than :data:`MAX_BOX_EXTENT_M`, or not finite."""
    xy = np.asarray(centre_base_xy, dtype=float)
    length, width = np.asarray(length_m, dtype=float), np.asarray(width_m, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        ok = (
            (np.hypot(xy[:, 0], xy[:, 1]) <= MAX_BOX_RANGE_M)
            & (length <= MAX_BOX_EXTENT_M)
            & (width <= MAX_BOX_EXTENT_M)
        )
    return np.asarray(~ok)


class WorldHistogram(NamedTuple):
    """A world-frame raster: ``values[iy, ix]`` covers x from ``origin_xy[0] + ix * cell_m``."""

    values: np.ndarray
    """(H, W) counts or scores."""
    origin_xy: np.ndarray
    """(2,) world (x, y) of the corner of cell [0, 0] (its smallest x and y)."""
    cell_m: float


def footprint_histogram(boxes: Boxes, cell_m: float = FREQUENCY_CELL_M) -> WorldHistogram:
    """Accumulate box footprints ``(B,)`` into a world-frame count histogram."""
    if len(boxes.t_s) == 0:
        return WorldHistogram(np.zeros((1, 1), np.float32), np.zeros(2), cell_m)
    for name, values in (
        ("xy_world", boxes.xy_world),
        ("yaw_world", boxes.yaw_world),
        ("length_m", boxes.length_m),
        ("width_m", boxes.width_m),
    ):
        if not np.isfinite(values).all():
            raise DataError(f"footprint histogram: boxes' {name} holds NaN or infinite values")
    half_diag = float(np.max(np.hypot(boxes.length_m, boxes.width_m))) / 2
    reach = int(np.ceil(half_diag / cell_m)) + 1
    if (2 * reach + 1) ** 2 > _MAX_FOOTPRINT_CELLS:
        raise DataError(
            f"footprint histogram: a box {2 * half_diag:.3g} m across covers more than "
            f"{_MAX_FOOTPRINT_CELLS} cells of {cell_m} m; expected pedestrian-sized boxes"
        )
    lo = np.floor((boxes.xy_world.min(axis=0) - half_diag) / cell_m - 1) * cell_m
    hi = boxes.xy_world.max(axis=0) + half_diag + cell_m
    span = hi - lo
    if float(np.prod(span / cell_m)) > MAX_RASTER_CELLS:
        raise DataError(
            f"footprint histogram: the boxes span {span[0]:.3g} m x {span[1]:.3g} m in the world "
            f"frame, more than {MAX_RASTER_CELLS} cells of {cell_m} m; is a box or a pose far "
            "off (check the labels and the odometry)?"
        )
    shape = np.ceil(span / cell_m).astype(int)[::-1]  # (H, W)
    counts = np.zeros(int(shape[0] * shape[1]), np.float64)
    off = np.arange(-reach, reach + 1)
    oy, ox = np.meshgrid(off, off, indexing="ij")
    offsets = np.stack([ox.ravel(), oy.ravel()], axis=-1)  # (K, 2) in (ix, iy)
    chunk = max(1, 2_000_000 // len(offsets))
    for a in range(0, len(boxes.t_s), chunk):
        xy = boxes.xy_world[a : a + chunk]
        yaw = boxes.yaw_world[a : a + chunk]
        half_l = boxes.length_m[a : a + chunk, None] / 2
        half_w = boxes.width_m[a : a + chunk, None] / 2
        centre_cell = np.floor((xy - lo) / cell_m).astype(np.int64)  # (b, 2) (ix, iy)
        cells = centre_cell[:, None, :] + offsets[None]  # (b, K, 2)
        d = (cells + 0.5) * cell_m + lo - xy[:, None, :]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        along = c * d[..., 0] + s * d[..., 1]
        across = -s * d[..., 0] + c * d[..., 1]
        inside = (np.abs(along) <= half_l) & (np.abs(across) <= half_w)
        inside[:, len(offsets) // 2] = True  # the centre cell always counts
        hit = cells[inside]
        counts += np.bincount(hit[:, 1] * shape[1] + hit[:, 0], minlength=len(counts))
    return WorldHistogram(counts.reshape(shape).astype(np.float32), lo, cell_m)


def normalise_frequency(counts: np.ndarray, std_over_occupied: bool = True) -> np.ndarray:
    """Counts divided by their standard deviation, clipped to [0, 1] (same shape, float32).

    With ``std_over_occupied`` the deviation is taken over cells with a count, else over all
    cells. A histogram whose deviation is 0 (empty, or all counts equal) maps counts > 0 to 1.
    """
    values = np.asarray(counts, dtype=np.float64)
    pool = values[values > 0] if std_over_occupied else values.ravel()
    std = float(np.std(pool)) if pool.size else 0.0
    if std <= 0:
        return (values > 0).astype(np.float32)
    return np.asarray(np.clip(values / std, 0.0, 1.0), dtype=np.float32)


def crop_to_bev(scores: WorldHistogram, world_T_base: np.ndarray) -> np.ndarray:
    """The ``(100, 100)`` BEV-grid crop of a world score map for one scan's pose."""
    centres = cell_centres(BEV_CELL_M)  # (H, W, 2)
    q = scores.cell_m / 2
    sub = np.array([[-q, -q], [q, -q], [-q, q], [q, q]]) if scores.cell_m < BEV_CELL_M else None
    pts = centres[:, :, None, :] + (sub if sub is not None else np.zeros((1, 2)))  # (H, W, S, 2)
    world = transform_points(world_T_base, pts.reshape(-1, 2))
    ix = np.floor((world[:, 0] - scores.origin_xy[0]) / scores.cell_m).astype(np.int64)
    iy = np.floor((world[:, 1] - scores.origin_xy[1]) / scores.cell_m).astype(np.int64)
    h, w = scores.values.shape
    ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    vals = np.zeros(len(world), np.float32)
    vals[ok] = scores.values[iy[ok], ix[ok]]
    return np.asarray(vals.reshape(pts.shape[:3]).mean(axis=2), dtype=np.float32)
