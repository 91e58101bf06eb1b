"""Checks of one LiDAR scan as an array, shared by :func:`egonemo.read_scan` and
:meth:`egonemo.MoDEstimator.estimate`, so that the CLI and the Python API refuse the same scans.

A malformed scan does not crash the model: it gives a confident map of the wrong place. What is
checked, and why:

- **Shape**: ``(N, 3)`` or ``(N, 4)`` x, y, z[, intensity]. A ``(3, N)`` or ``(4, N)`` array
  with N > 4 is refused as transposed (it would read as 3 or 4 points of N values); an empty
  array is refused.
- **Type**: a float is expected. Integer arrays are accepted and read as floats: the sensors and
  drivers that write integer coordinates write millimetres or centimetres, which the units check
  then refuses with the factor, and integer metres (1 m steps) are coarse but not wrong. Bool,
  complex and structured arrays are refused.
- **No-return rows**: rows exactly (0, 0, 0), what many drivers write where a beam came back
  empty, and rows with a NaN or infinite coordinate. :func:`drop_no_returns` drops and counts
  them (a :class:`DroppedPointsWarning`, which ``read_scan`` issues); :func:`check_points`
  leaves them in place, counts them and keeps them out of its statistics, and warns about
  (0, 0, 0) rows, which the model would read as returns at the base origin. A scan with no other
  row is refused.
- **Units**: metres. A scan is refused as centimetres or millimetres (with the factor) when its
  horizontal spread (the median distance of its points from their median x, y) exceeds
  :data:`MAX_SPREAD_M` or its height spread (z's 90th minus 10th percentile) exceeds
  :data:`MAX_HEIGHT_SPREAD_M`. Both are medians and central quantiles, and centred, so a few far
  returns (an outdoor scan reaches 100–120 m) move neither, and neither depends on where the
  frame's origin is. The factor (100 or 1000) is the power of ten that brings the geometric
  mean of the two spreads, over their typical metre values :data:`TYPICAL_SPREAD_M` and
  :data:`TYPICAL_HEIGHT_SPREAD_M`, nearest to 1.
- **Crop**: some valid point must lie in the 20 m crop (:data:`egonemo.data.grid.CROP_HALF_M`);
  without one the model sees an empty grid and still predicts a plausible-looking map.
- **Frame** (a warning, :class:`ScanFrameWarning`): the model expects the floor about
  :data:`NOMINAL_BASE_HEIGHT_M` below the base origin. The floor of the
  points in the crop (:func:`egonemo.model.occupancy.estimate_floor_z`, the estimate the
  occupancy input uses) more than :data:`FLOOR_TOLERANCE_M` away says the scan is in another
  frame (a sensor's, or one on the floor), and the warning says which height or translation
  would fix it.

Statistics read at most :data:`MAX_SAMPLE_POINTS` valid points, at an even stride through them
(:func:`sample_step`);
only the row masks pass over the whole array, so :func:`check_points` costs about 0.25 ms for a
30,000-point scan. It reads numpy arrays (read-only memory maps included) and torch tensors (on
their device) without copying them.
"""

from __future__ import annotations

import math
import sys
import warnings
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from egonemo.data.grid import CROP_HALF_M
from egonemo.errors import DataError

if TYPE_CHECKING:
    from torch import Tensor

NOMINAL_BASE_HEIGHT_M = 0.74
"""Height of the base origin above the floor on JRDB's robot (the simulator draws 0.72–0.76 m):
where a model trained on JRDB-like data expects the floor (at z ≈ −0.74 m)."""
NOMINAL_FLOOR_Z_M = -NOMINAL_BASE_HEIGHT_M
"""Where the model expects the floor in the base frame, metres."""
FLOOR_TOLERANCE_M = 0.3
"""A scan's floor further than this from :data:`NOMINAL_FLOOR_Z_M` gets a
:class:`ScanFrameWarning`, metres. Robots differ by a few centimetres (the simulator draws
0.72–0.76 m); a sensor's frame is usually 0.3 m or more above the base's."""
MAX_SPREAD_M = 150.0
"""Largest horizontal spread of a metre scan (median distance of the points from their median
x, y), metres. A ground robot's LiDAR sees most of its returns within 30 m, so even an open
outdoor scan spreads under 50 m; the same corridor in centimetres spreads hundreds."""
MAX_HEIGHT_SPREAD_M = 30.0
"""Largest height spread of a metre scan (z's 90th minus 10th percentile), metres. Floors,
walls and ceilings span 1–5 m, a street with buildings under 20 m; in centimetres a sensor
0.7 m above the floor alone gives 70."""
TYPICAL_SPREAD_M = 8.0
"""A typical horizontal spread of a metre scan, metres: the unit of the factor's choice."""
TYPICAL_HEIGHT_SPREAD_M = 2.0
"""A typical height spread of a metre scan, metres: the unit of the factor's choice."""
MAX_SAMPLE_POINTS = 2048
"""Most points the statistics (units, floor) read: the valid points at an even stride. A median
of 2048 points lies within about 3 % of the points' spread from the whole scan's, far inside
the factor of 10 between units."""
MIN_POINTS_FOR_STATISTICS = 50
"""Fewest valid points (in the crop, for the floor) the units and frame checks judge; fewer are
passed unjudged (a test cloud of a handful of points is not a scan to judge by quantiles)."""


class ScanWarning(UserWarning):
    """A scan that egonemo reads, but not as it is: a fix the user can make."""


class ScanFrameWarning(ScanWarning):
    """A scan whose floor is not where the model expects it in the base frame."""


class DroppedPointsWarning(ScanWarning):
    """Rows of a scan that are not returns: (0, 0, 0) rows and rows with a non-finite value.

    Raised through :func:`warnings.warn` by :func:`drop_no_returns` (which drops them) and
    :func:`check_points` (which only counts the (0, 0, 0) rows), with the counts as fields.
    """

    def __init__(self, message: str, num_no_return: int, num_non_finite: int, num_rows: int):
        super().__init__(message)
        self.num_no_return = num_no_return
        """Rows exactly (0, 0, 0)."""
        self.num_non_finite = num_non_finite
        """Rows with a NaN or infinite x, y or z (or, from a PCD file, intensity)."""
        self.num_rows = num_rows
        """Rows of the scan before any was dropped."""

    def __reduce__(self) -> tuple[type[DroppedPointsWarning], tuple[str, int, int, int]]:
        # Pickled whole (an error under simplefilter("error"), raised in a worker process).
        return type(self), (str(self), self.num_no_return, self.num_non_finite, self.num_rows)


class ScanSummary(NamedTuple):
    """What :func:`check_points` found in a scan that passed it."""

    num_rows: int
    """Rows of the array."""
    num_non_finite: int
    """Rows with a NaN or infinite x, y or z."""
    num_no_return: int
    """Rows exactly (0, 0, 0)."""
    spread_m: float
    """Horizontal spread (median distance from the median x, y), metres; NaN when not judged."""
    height_spread_m: float
    """z's 90th minus 10th percentile, metres; NaN when not judged."""
    floor_z_m: float
    """The floor's z in the crop, metres; NaN when not judged (or ``warn=False``)."""


def check_shape(shape: tuple[int, ...], kind: str, source: str, wide: bool = False) -> None:
    """Raise :class:`DataError` unless ``shape`` is ``(N, 3)`` or ``(N, 4)`` (``wide``: or more
    columns, which a reader drops) with N ≥ 1, of a numeric ``kind`` (numpy's dtype kind:
    ``f``, ``i`` or ``u``).

    ``source`` names the scan in the message (``scan path/x.npy``, ``points``).
    """
    wanted = "(N, 3) or (N, >=4)" if wide else "(N, 3) or (N, 4)"
    max_columns = sys.maxsize if wide else 4
    if len(shape) == 2 and shape[0] in (3, 4) and shape[1] > 4:
        raise DataError(
            f"{source}: a {shape} array looks transposed ({shape[0]} rows of {shape[1]} "
            f"values, which would read as {shape[0]} points); expected {wanted} rows of x, y, "
            "z[, intensity]: pass points.T"
        )
    if len(shape) != 2 or not 3 <= shape[1] <= max_columns:
        raise DataError(
            f"{source}: expected an {wanted} array of x, y, z[, intensity] in metres, got "
            f"shape {shape}"
        )
    if kind not in "fiu":
        raise DataError(
            f"{source}: expected float x, y, z[, intensity] (integers are read as floats), got "
            f"dtype kind {kind!r} (b: bool, c: complex, V: structured, O: objects)"
        )
    if shape[0] == 0:
        raise DataError(f"{source} holds no points (an empty {shape} array)")


def drop_no_returns(
    points: np.ndarray, source: str, num_non_finite: int = 0, stacklevel: int = 2
) -> np.ndarray:
    """``points (N, ≥3)`` without its (0, 0, 0) rows and its rows with a non-finite x, y or z
    (a copy), warning with a :class:`DroppedPointsWarning` that counts them when there are any.

    ``num_non_finite``: rows the reader already dropped for a non-finite value (added to the
    count, and to the rows reported); ``stacklevel`` as :func:`warnings.warn`'s, counted from
    the caller. Raises :class:`DataError` when no row is left.
    """
    xyz = points[:, :3]
    finite = np.isfinite(xyz).all(axis=1)
    zero = (xyz == 0).all(axis=1)
    keep = finite & ~zero
    num_rows = len(points) + num_non_finite
    dropped_non_finite = num_non_finite + int((~finite).sum())
    num_zero = int(zero.sum())
    kept: np.ndarray = points[keep]
    if len(kept) == 0:
        _refuse_empty(source, num_rows, dropped_non_finite, num_zero)
    if dropped_non_finite or num_zero:
        parts = [f"{num_zero} no-return points (0, 0, 0)"] if num_zero else []
        if dropped_non_finite:
            parts.append(f"{dropped_non_finite} non-finite points")
        warnings.warn(
            DroppedPointsWarning(
                f"{source}: dropped {' and '.join(parts)} of its {num_rows} rows",
                num_zero,
                dropped_non_finite,
                num_rows,
            ),
            stacklevel=stacklevel,
        )
    return kept


def check_points(
    points: npt.ArrayLike | Tensor, source: str = "points", warn: bool = True, stacklevel: int = 2
) -> ScanSummary:
    """Check one base-frame scan ``(N, 3|4)`` x, y, z[, intensity] (metres) before the model
    reads it; the module docstring says what and why.

    Raises :class:`DataError` naming ``source`` for a malformed array, one without a valid
    point, one in centimetres or millimetres, and one with no point in the crop. With ``warn``
    it also warns about (0, 0, 0) rows (:class:`DroppedPointsWarning`) and a floor away from
    the base frame's (:class:`ScanFrameWarning`), ``stacklevel`` as :func:`warnings.warn`'s,
    counted from the caller. Nothing is copied but a sample of at most
    :data:`MAX_SAMPLE_POINTS` rows; a tensor is read on its device.
    """
    torch = sys.modules.get("torch")  # a tensor implies torch is loaded; never import it here
    if torch is not None and isinstance(points, torch.Tensor):
        dtype = points.dtype
        kind = "f" if dtype.is_floating_point else "c" if dtype.is_complex else "i"
        check_shape(tuple(points.shape), "b" if dtype == torch.bool else kind, source)
        tensor = points.detach()
        if tensor.device.type == "cpu":  # numpy's passes are faster on the CPU, and no copy
            rows = _Rows(tensor[:, :3].numpy())
        else:
            rows = _TensorRows(tensor[:, :3])
    else:
        array = np.asarray(points)
        check_shape(array.shape, array.dtype.kind, source)
        rows = _Rows(array[:, :3])
    if rows.num_valid == 0:
        _refuse_empty(source, rows.num_rows, rows.num_non_finite, rows.num_zero)
    spread_m = height_spread_m = floor_z_m = math.nan
    sample = rows.sample(rows.valid, rows.num_valid)
    if len(sample) >= MIN_POINTS_FOR_STATISTICS:
        spread_m, height_spread_m = spreads(sample)
        check_units(spread_m, height_spread_m, source)
    inside = sample.compress(in_crop(sample), axis=0)
    if len(inside) == 0 or (warn and len(inside) < MIN_POINTS_FOR_STATISTICS):
        inside = rows.sample_in_crop()  # the sample holds too few: all the scan's rows
        if len(inside) == 0:
            _refuse_outside_crop(source, rows.num_valid, rows.valid_xy_bounds())
    if warn:
        if rows.num_zero:
            warnings.warn(
                DroppedPointsWarning(
                    f"{source}: {rows.num_zero} of its {rows.num_rows} rows are exactly (0, 0, "
                    "0), what many sensors write for 'no return'; the model reads them as "
                    "returns at the base origin: drop them (egonemo.read_scan does)",
                    rows.num_zero,
                    0,
                    rows.num_rows,
                ),
                stacklevel=stacklevel,
            )
        if len(inside) >= MIN_POINTS_FOR_STATISTICS:
            floor_z_m = floor_z(inside)
            advice = frame_advice(floor_z_m)
            if advice is not None:
                warnings.warn(ScanFrameWarning(f"{source}: {advice}"), stacklevel=stacklevel)
    return ScanSummary(
        rows.num_rows, rows.num_non_finite, rows.num_zero, spread_m, height_spread_m, floor_z_m
    )


def sample_step(count: int) -> int:
    """The stride that samples at most :data:`MAX_SAMPLE_POINTS` of ``count`` rows: the
    smallest one large enough that is prime to 2, 3 and 5.

    A stride sharing a factor with the rows' period would sample some of them only: the lasers
    a driver interleaves (16, 32, 40, 64 or 128 of them), the coordinates of an x, y, z-only
    file read four values a row (period 3).
    """
    step = max(1, math.ceil(count / MAX_SAMPLE_POINTS))
    while math.gcd(step, 30) != 1:
        step += 1
    return step


def in_crop(xy: Any) -> Any:
    """``(N,)`` bool (numpy or torch, as ``xy``): which rows of ``xy (N, ≥2)`` lie in the crop
    (:func:`egonemo.data.grid.in_crop`'s rule, without its copy)."""
    x, y = xy[:, 0], xy[:, 1]
    inside = x >= -CROP_HALF_M
    inside &= x < CROP_HALF_M
    inside &= y >= -CROP_HALF_M
    inside &= y < CROP_HALF_M
    return inside


def spreads(xyz: np.ndarray) -> tuple[float, float]:
    """Horizontal and height spreads of points ``(N, ≥3)`` (their units): the median distance
    from the median x, y, and z's 90th minus 10th percentile (nearest-rank order statistics)."""
    (cx,), (cy,) = order_statistics(xyz[:, 0], (0.5,)), order_statistics(xyz[:, 1], (0.5,))
    dx, dy = xyz[:, 0] - cx, xyz[:, 1] - cy
    (spread,) = order_statistics(np.sqrt(dx * dx + dy * dy), (0.5,))
    low, high = order_statistics(xyz[:, 2], (0.1, 0.9))
    return float(spread), float(high - low)


def order_statistics(values: np.ndarray, quantiles: tuple[float, ...]) -> np.ndarray:
    """The ``quantiles`` of ``values (N,)``, N ≥ 1, by nearest rank (value ``round(q (N − 1))``
    of the sorted values): a partition, several times faster than :func:`numpy.quantile`."""
    ranks = [round(q * (len(values) - 1)) for q in quantiles]
    return np.partition(values, ranks)[ranks]


def check_units(spread: float, height_spread: float, source: str) -> None:
    """Raise :class:`DataError` with the factor when the spreads (:func:`spreads`) say the
    scan is not in metres (:data:`MAX_SPREAD_M`, :data:`MAX_HEIGHT_SPREAD_M`)."""
    if spread <= MAX_SPREAD_M and height_spread <= MAX_HEIGHT_SPREAD_M:
        return
    ratios = [spread / TYPICAL_SPREAD_M]
    if height_spread > 0:  # a planar cloud has none to tell
        ratios.append(height_spread / TYPICAL_HEIGHT_SPREAD_M)
    scale = float(np.exp(np.mean(np.log(ratios))))
    factor, unit = (1000, "millimetres") if math.log10(scale) > 2.5 else (100, "centimetres")
    raise DataError(
        f"{source} looks like {unit}: divide its x, y, z by {factor} (points[:, :3] / {factor}) "
        f"to give metres. Its points spread {spread:.4g} across (median distance from their "
        f"centre) and {height_spread:.4g} in height (z's 10th to 90th percentile), where a scan "
        f"in metres spreads under {MAX_SPREAD_M:g} and {MAX_HEIGHT_SPREAD_M:g}"
    )


def floor_z(xyz: np.ndarray) -> float:
    """The floor's z of points ``(N, ≥3)``, metres: :func:`egonemo.model.occupancy.
    estimate_floor_z` (the median z of the lowest tenth), as the occupancy input finds it."""
    import torch

    from egonemo.model.occupancy import estimate_floor_z

    return float(estimate_floor_z(torch.from_numpy(np.ascontiguousarray(xyz))))


def frame_advice(floor_z_m: float) -> str | None:
    """What to do about a base-frame floor at ``floor_z_m`` (metres), or None when it is within
    :data:`FLOOR_TOLERANCE_M` of :data:`NOMINAL_FLOOR_Z_M`."""
    shift = NOMINAL_FLOOR_Z_M - floor_z_m  # what the cloud's z lacks
    if abs(shift) <= FLOOR_TOLERANCE_M:
        return None
    said = (
        f"the floor is at z = {floor_z_m:.2f} m, expected about {NOMINAL_FLOOR_Z_M:.2f} m in the "
        "base frame, so the model reads the scan at the wrong height."
    )
    if floor_z_m < -0.05:  # below the origin: a sensor's frame, or a base height given wrong
        return (
            f"{said} If the scan is in the sensor's frame, give the sensor's height above the "
            "floor: --base-height H (Python: read_scan(path, base_height=H)); here "
            f"H ≈ {-floor_z_m:.2f} m. If a height or a --base-transform was given, change the "
            f"height or the transform's z translation by {shift:+.2f} m"
        )
    return (
        f"{said} The scan's frame has its origin on the floor (as ROS's base_footprint) or "
        "below it: give a --base-transform (Python: read_scan(path, base_transform=M)) whose z "
        f"translation is {shift:.2f} m (for a level scan: 1,0,0,0, 0,1,0,0, 0,0,1,{shift:.2f}, "
        "0,0,0,1), or change the given one's by as much"
    )


def _refuse_empty(source: str, num_rows: int, num_non_finite: int, num_zero: int) -> None:
    if num_zero == 0:
        raise DataError(f"{source} holds no finite point ({num_rows} rows)")
    raise DataError(
        f"{source} holds no return: of its {num_rows} rows, {num_zero} are (0, 0, 0) (no "
        f"return) and {num_non_finite} non-finite"
    )


def _refuse_outside_crop(source: str, num_valid: int, bounds: np.ndarray) -> None:
    (x_lo, y_lo), (x_hi, y_hi) = bounds
    raise DataError(
        f"{source}: none of its {num_valid} points lies in the crop |x|, |y| < "
        f"{CROP_HALF_M:g} m around the sensor (x in [{x_lo:.1f}, {x_hi:.1f}] m, y in "
        f"[{y_lo:.1f}, {y_hi:.1f}] m); is it in the robot's base frame?"
    )


class _Rows:
    """Row counts of one scan ``xyz (N, 3)`` (a numpy view) and samples of its valid rows."""

    def __init__(self, xyz: Any) -> None:
        self.xyz = xyz
        # Column by column: numpy's reduction over the short axis (.all(axis=1)) is ~20x slower.
        x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        valid = self._isfinite(x)
        valid &= self._isfinite(y)
        valid &= self._isfinite(z)
        self.num_rows = len(valid)
        self.num_non_finite = self.num_rows - self._count(valid)
        # (0, 0, 0) rows are few: look at the y and z of the rows with x == 0 only.
        candidates = self._index(self._is_zero(x))
        zero = candidates[(y[candidates] == 0) & (z[candidates] == 0)]
        valid[zero] = False
        self.valid = valid
        """``(N,)`` bool: finite and not (0, 0, 0)."""
        self.num_zero = len(zero)
        self.num_valid = self.num_rows - self.num_non_finite - self.num_zero

    def sample(self, mask: Any, count: int) -> np.ndarray:
        """``(≤ MAX_SAMPLE_POINTS, 3)`` float64 rows of ``mask`` (``count`` of them), at an
        even stride."""
        step = sample_step(count)
        if count == self.num_rows:  # every row: a strided view, no index
            return self._take(slice(None, None, step))
        return self._take(self._index(mask)[::step])

    def sample_in_crop(self) -> np.ndarray:
        """:meth:`sample` of the valid rows in the crop (a pass over the whole scan)."""
        mask = in_crop(self.xyz)
        mask &= self.valid
        return self.sample(mask, self._count(mask))

    def valid_xy_bounds(self) -> np.ndarray:
        """``(2, 2)`` min and max x, y of the valid rows."""
        xy = self._take(self._index(self.valid))[:, :2]
        return np.stack([xy.min(axis=0), xy.max(axis=0)])

    @staticmethod
    def _isfinite(column: Any) -> Any:
        return np.isfinite(column)

    @staticmethod
    def _is_zero(column: Any) -> Any:
        # A comparison over a strided column is ~8x slower than over a contiguous copy of it.
        return np.ascontiguousarray(column) == 0

    @staticmethod
    def _count(mask: Any) -> int:
        return int(np.count_nonzero(mask))

    @staticmethod
    def _index(mask: Any) -> Any:
        return np.flatnonzero(mask)

    def _take(self, index: Any) -> np.ndarray:
        return np.asarray(self.xyz[index], dtype=np.float64)


class _TensorRows(_Rows):
    """:class:`_Rows` of a tensor off the CPU: the passes run on its device, samples come back."""

    @staticmethod
    def _isfinite(column: Any) -> Any:
        return column.isfinite()

    @staticmethod
    def _is_zero(column: Any) -> Any:
        return column == 0

    @staticmethod
    def _count(mask: Any) -> int:
        return int(mask.sum())

    @staticmethod
    def _index(mask: Any) -> Any:
        return mask.nonzero()[:, 0]

    def _take(self, index: Any) -> np.ndarray:
        return np.asarray(self.xyz[index].double().cpu().numpy())
