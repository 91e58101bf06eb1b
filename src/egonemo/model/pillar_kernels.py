"""The pillar encoder's per-point work as compiled loops (numba), for the CPU.

PointPillars' encoder maps every point's 9 decorated features through one linear layer and
keeps, per pillar and channel, the max. That linear map splits exactly into a part that varies
within a pillar and one constant over it (:func:`~egonemo.model.pillars.split_pillar_weights`):
on a point's (dx, dy, z, intensity), dx and dy its offset to the pillar centre, and on the
pillar's centre and point mean. So each point costs 4 products per channel instead of 9, the
pillar means are needed only once the max is known, and no ``(N, 9)`` or ``(N, C)`` tensor is
ever built. These kernels do the per-point loops:

- :func:`pillar_cells`: each point's flat pillar and its (dx, dy, z, intensity), one loop with no
  dependence between points;
- inference (:mod:`egonemo.model.inference`): :func:`max_into_canvas` keeps each pillar's max
  of the point part in the channels-last canvas, :func:`finish_canvas` adds each pillar's
  constant part and the ReLU;
- training (:class:`~egonemo.model.pillars.PillarEncoder` on the CPU): :func:`pillar_sums`
  gives the counts, sums and second moments from which BatchNorm's batch statistics follow,
  :func:`point_max` the max of the point part per pillar and :func:`point_max_grad` its
  gradient with respect to the point weights (each pillar's gradient to the first point that
  holds its max).

Written by hand because no library does PointPillars' dense scatter on a CPU without compiled
extensions (spconv, mmcv, torch_scatter), and numba is already used here. One thread: a second
one, sharing the pillars, was slower at inference (torch's OpenMP workers spin after each op
and compete with it). ``np.fmax`` rather than ``a if a > b else b`` wherever a max is stored:
LLVM turns the latter's store into a masked vector store, which is slow on AMD's CPUs (the
inference loop took 2.4× as long on a Zen 3).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy")
def pillar_cells(
    points: np.ndarray,
    starts: np.ndarray,
    n: int,
    half_m: np.float32,
    cell_m: np.float32,
    z_lo: np.float32,
    z_hi: np.float32,
    pillar: np.ndarray,
    local: np.ndarray,
) -> None:  # pragma: no cover (compiled; tested through its callers)
    """Each point's flat pillar and its local coordinates.

    ``points (N, 3|4)`` float32 holds B clouds, cloud b in rows ``starts[b]:starts[b + 1]``.
    Writes ``pillar (N,)`` int32, the flat index ``b·n·n + iy·n + ix`` (−1: dropped, i.e. not
    finite, outside the crop or the z range ``[z_lo, z_hi)``), and ``local (N, 4)`` float32:
    the offset to the pillar centre (dx, dy), z and the intensity (0 for 3 columns). The cell
    and centre arithmetic is :class:`~egonemo.model.pillars.FlatPoints`' and
    :func:`~egonemo.model.pillars.decorate`'s, in float32.
    """
    dims = points.shape[1]
    half = np.float32(0.5)
    for b in range(len(starts) - 1):
        offset = np.int32(b * n * n)
        for i in range(starts[b], starts[b + 1]):
            x, y, z = points[i, 0], points[i, 1], points[i, 2]
            intensity = points[i, 3] if dims == 4 else np.float32(0.0)
            fx = np.floor((x + half_m) / cell_m)
            fy = np.floor((y + half_m) / cell_m)
            finite = np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & np.isfinite(intensity)
            inside = (z >= z_lo) & (z < z_hi) & (fx >= 0) & (fx < n) & (fy >= 0) & (fy < n)
            keep = finite & inside
            ix = np.int32(fx) if keep else np.int32(0)
            iy = np.int32(fy) if keep else np.int32(0)
            pillar[i] = offset + iy * np.int32(n) + ix if keep else np.int32(-1)
            local[i, 0] = x - (-half_m + (np.float32(ix) + half) * cell_m)
            local[i, 1] = y - (-half_m + (np.float32(iy) + half) * cell_m)
            local[i, 2] = z
            local[i, 3] = intensity


@numba.njit(cache=True, nogil=True, error_model="numpy")
def max_into_canvas(
    points: np.ndarray,
    pillar: np.ndarray,
    local: np.ndarray,
    point_weight: np.ndarray,
    canvas: np.ndarray,
    count: np.ndarray,
    total: np.ndarray,
) -> None:  # pragma: no cover (compiled; tested through the inference form)
    """The max of each pillar's point part into ``canvas (P, C)``; its points' count and sums.

    ``point_weight (4, C)``; ``count (P,)`` and ``total (P, 3)`` are zeros on entry; a
    pillar's first point writes its row (rows of empty pillars are left as they are).
    """
    channels = canvas.shape[1]
    for i in range(len(pillar)):
        p = pillar[i]
        if p < 0:
            continue
        dx, dy, z, intensity = local[i, 0], local[i, 1], local[i, 2], local[i, 3]
        first = count[p] == 0
        count[p] += np.float32(1.0)
        total[p, 0] += points[i, 0]
        total[p, 1] += points[i, 1]
        total[p, 2] += z
        # Channels innermost: the loop vectorises (8 channels per AVX2 op).
        if first:
            for j in range(channels):
                a = dx * point_weight[0, j] + dy * point_weight[1, j]
                canvas[p, j] = a + (z * point_weight[2, j] + intensity * point_weight[3, j])
        else:
            for j in range(channels):
                a = dx * point_weight[0, j] + dy * point_weight[1, j]
                v = a + (z * point_weight[2, j] + intensity * point_weight[3, j])
                canvas[p, j] = np.fmax(canvas[p, j], v)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def finish_canvas(
    n: int,
    half_m: np.float32,
    cell_m: np.float32,
    pillar_weight: np.ndarray,
    bias: np.ndarray,
    canvas: np.ndarray,
    count: np.ndarray,
    total: np.ndarray,
) -> None:  # pragma: no cover (compiled; tested through the inference form)
    """Each pillar's constant part (``pillar_weight (5, C)`` on its centre and mean, ``bias``)
    and the ReLU, in the ``(n·n, C)`` canvas of one cloud; empty pillars read 0."""
    channels = canvas.shape[1]
    half = np.float32(0.5)
    for iy in range(n):
        cy = -half_m + (np.float32(iy) + half) * cell_m
        for ix in range(n):
            p = iy * n + ix
            c = count[p]
            if c == 0:
                canvas[p, :] = 0.0
                continue
            cx = -half_m + (np.float32(ix) + half) * cell_m
            mx, my, mz = total[p, 0] / c - cx, total[p, 1] / c - cy, total[p, 2] / c
            for j in range(channels):
                a = bias[j] + cx * pillar_weight[0, j] + cy * pillar_weight[1, j]
                b = mx * pillar_weight[2, j] + (my * pillar_weight[3, j] + mz * pillar_weight[4, j])
                canvas[p, j] = np.fmax(canvas[p, j] + (a + b), np.float32(0.0))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def pillar_sums(
    points: np.ndarray, pillar: np.ndarray, local: np.ndarray, num_pillars: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover (compiled)
    """Per pillar: the point count ``(P,)`` and the sums of x, y, z ``(P, 3)`` (float32, in
    point order, as torch's ``index_add``), the sums of the local coordinates ``(P, 4)``
    (float64); and over all kept points the Gram matrix of the local coordinates ``(4, 4)``
    (float64). With the pillar centres and means they give the 9 features' first and second
    moments (:func:`~egonemo.model.pillars.feature_moments`)."""
    count = np.zeros(num_pillars, np.float32)
    total = np.zeros((num_pillars, 3), np.float32)
    local_sum = np.zeros((num_pillars, 4))
    gram = np.zeros((4, 4))
    for i in range(len(pillar)):
        p = pillar[i]
        if p < 0:
            continue
        count[p] += np.float32(1.0)
        total[p, 0] += points[i, 0]
        total[p, 1] += points[i, 1]
        total[p, 2] += points[i, 2]
        for a in range(4):
            g = np.float64(local[i, a])
            local_sum[p, a] += g
            for b in range(a, 4):
                gram[a, b] += g * local[i, b]
    for a in range(4):
        for b in range(a):
            gram[a, b] = gram[b, a]
    return count, total, local_sum, gram


@numba.njit(cache=True, nogil=True, error_model="numpy")
def point_max(
    local: np.ndarray, slot: np.ndarray, weight: np.ndarray, num_slots: int
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover (compiled; tested through PillarEncoder)
    """Per non-empty pillar and channel, the max over its points of ``local @ weight``
    (``weight (4, C)``), ``(K, C)`` float32, and the first point that holds it, ``(K, C)``
    int32. The index is updated arithmetically (``arg + (i − arg)·[v > max]``), not by a
    conditional store, which would become a masked vector store."""
    channels = weight.shape[1]
    values = np.full((num_slots, channels), -np.inf, np.float32)
    arg = np.zeros((num_slots, channels), np.int32)
    for i in range(len(slot)):
        k = slot[i]
        if k < 0:
            continue
        dx, dy, z, intensity = local[i, 0], local[i, 1], local[i, 2], local[i, 3]
        index = np.int32(i)
        for j in range(channels):
            a = dx * weight[0, j] + dy * weight[1, j]
            v = a + (z * weight[2, j] + intensity * weight[3, j])
            old = values[k, j]
            arg[k, j] += (index - arg[k, j]) * np.int32(v > old)
            values[k, j] = np.fmax(old, v)
    return values, arg


@numba.njit(cache=True, nogil=True, error_model="numpy")
def point_max_grad(
    local: np.ndarray, arg: np.ndarray, grad: np.ndarray
) -> np.ndarray:  # pragma: no cover (compiled; tested through PillarEncoder)
    """The gradient of :func:`point_max` with respect to its weight, ``(4, C)`` float64, for
    the output gradient ``grad (K, C)``: each pillar's gradient goes to the first of its points
    that holds the max (``arg``), also where points tie (duplicates): the gradient of the max
    through one of its arguments. (:class:`~egonemo.model.pillars.PillarMax`, on other
    devices, gives each tied point the full gradient.)"""
    num_slots, channels = grad.shape
    out = np.zeros((4, channels))
    for k in range(num_slots):
        for j in range(channels):
            g = np.float64(grad[k, j])
            i = arg[k, j]
            for a in range(4):
                out[a, j] += g * local[i, a]
    return out
