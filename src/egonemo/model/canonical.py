"""A canonical frame for each scan: its walls turned diagonal to the pillar grid.

A deviation from the paper, off by default (``model.canonical: none``). The network reads a
scan through an axis-aligned pillar grid, so it is not equivariant to turns about the sensor:
its maps of one scan under different turns differ (docs/model.md, "Test-time rotations"), and
turns in which the walls cross the grid diagonally read best (the packaged model, on held-out
families: 1.53–1.55 nat per moving sample with walls at 45° to the grid, 1.55–1.59 with walls
along it, 1.57 for the scan as recorded). ``canonical: diagonal-walls`` therefore turns every
scan, in training and at inference, so that its dominant wall direction lies at 45° to the
grid, and turns the map back. A model trained so sees walls in one orientation (up to a
quarter turn) instead of all of them, which is less to learn and reads more consistently.

The dominant wall direction is the quadrupled-angle mean of the gradients of the occupancy
image (the structure tensor's orientation, for a four-fold pattern of walls): with θ the
direction of the Sobel gradient at each cell and w its squared magnitude,

    φ = ¼ atan2(Σ w sin 4θ, Σ w cos 4θ)                   (defined modulo 90°)

of the same height band as the occupancy input (0.3–2 m above the scan's floor). A turned scan
turns φ with it (modulo 90°, within about 4° on rooms turned by hand: the binary 0.2 m image
aliases oblique walls; tested), so the canonical frame is the same for every turn of a scan
up to a quarter turn. Training adds a random
quarter turn on top, so the network sees each scan in the four canonical orientations; at
inference ``rotations=4`` reads all four (``MoDEstimator(..., rotations=R)`` turns by
2πk/R from the canonical frame).

The image and the sums are computed by compiled loops (numba): :func:`_band_image` finds each
point's cell, the floor (by a radix selection of the heights rather than a sort) and the band
image; :func:`_quadrupled_gradient_sums` adds up the Sobel gradients g = gx + i·gy of the image,
whose terms w·e^{4iθ} are g⁴ / |g|², so no angle is computed. The image is
:func:`~egonemo.model.occupancy.occupancy_image`'s, with its float32 cell and height
arithmetic (tested cell for cell, and the angle against that torch form within 1e-6 rad). The
torch form made a dozen passes over the cloud (masks, gathers, a k-th value, a median): 2.7–3.7
ms per 36k-point scan on 2 threads, 3.8–4.1 ms on 1, against 0.30–0.33 ms compiled
(``benchmarks/bench_threads.py``; ``benchmarks/RESULTS.md``, "Threads on a busy CPU"). Written
by hand: no library computes a grid-free dominant orientation of a point cloud's walls.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch
from torch import Tensor

from egonemo.model.bev import BEVGrid

BAND_ABOVE_FLOOR_M = (0.3, 2.0)
"""The height band whose points are walls (the occupancy input's default band). Fixed, not a
setting: training and inference must find the same frame."""
FLOOR_QUANTILE = 0.1
"""The floor estimate's quantile (:func:`~egonemo.model.occupancy.estimate_floor_z`)."""


def wall_angle(points: Tensor, grid: BEVGrid) -> float:
    """The dominant wall direction of a cloud ``(N, ≥3)`` in the base frame, radians in
    [−π/4, π/4) (directions are modulo a quarter turn); 0 for a cloud with no wall in the band."""
    image = band_image(points, grid)
    s, c = _quadrupled_gradient_sums(image)
    if s == 0.0 and c == 0.0:
        return 0.0
    angle = math.atan2(s, c) / 4  # (−π/4, π/4]
    return angle - math.pi / 2 if angle >= math.pi / 4 else angle


def canonical_turn(points: Tensor, grid: BEVGrid) -> float:
    """The turn (radians, counter-clockwise) that brings the cloud's walls to 45° to the grid."""
    return math.pi / 4 - wall_angle(points, grid)


def wall_angle_torch(points: Tensor, grid: BEVGrid) -> float:
    """:func:`wall_angle` in the torch form the canonical frame was trained with: the occupancy
    image of :func:`~egonemo.model.occupancy.occupancy_image`, a Sobel convolution and the
    quadrupled-angle mean of its gradients. About 10× slower; kept as the reference that the
    compiled pass is tested and benchmarked against."""
    import torch.nn.functional as F

    from egonemo.model.occupancy import occupancy_image

    image = occupancy_image([points], grid, BAND_ABOVE_FLOOR_M, FLOOR_QUANTILE).cpu()
    sobel = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]])[None, None]
    gx = F.conv2d(image, sobel, padding=1)
    gy = F.conv2d(image, sobel.transpose(-1, -2), padding=1)
    theta = torch.atan2(gy, gx)
    weight = gx.square() + gy.square()
    s = float((weight * torch.sin(4 * theta)).sum())
    c = float((weight * torch.cos(4 * theta)).sum())
    if s == 0.0 and c == 0.0:
        return 0.0
    angle = math.atan2(s, c) / 4
    return angle - math.pi / 2 if angle >= math.pi / 4 else angle


def band_image(points: Tensor, grid: BEVGrid) -> np.ndarray:
    """The wall band's binary image ``(H, W)`` uint8 of a cloud ``(N, ≥3)``, indexed ``[iy, ix]``:
    :func:`~egonemo.model.occupancy.occupancy_image` of the cloud with the band and floor
    quantile of this module, by compiled loops over the points."""
    # No copy for a CPU float32 cloud: the kernel reads its first three columns in place.
    xyz = points.detach().to(device="cpu", dtype=torch.float32).numpy()
    n = grid.num_cells
    image = np.zeros((n, n), dtype=np.uint8)
    lo, hi = BAND_ABOVE_FLOOR_M
    _band_image(
        xyz,
        n,
        np.float32(grid.half_extent_m),
        np.float32(grid.cell_m),
        np.float32(lo),
        np.float32(hi),
        FLOOR_QUANTILE,
        image,
    )
    return image


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _band_image(
    xyz: np.ndarray,
    n: int,
    half_m: np.float32,
    cell_m: np.float32,
    lo_m: np.float32,
    hi_m: np.float32,
    quantile: float,
    image: np.ndarray,
) -> None:  # pragma: no cover (compiled; tested through band_image)
    """Set ``image[iy, ix] = 1`` for the points of ``xyz (N, ≥3)`` float32 in the crop whose
    height above the floor lies in ``[lo_m, hi_m)``.

    The floor is :func:`~egonemo.model.occupancy.estimate_floor_z`'s: the lower median of the
    points at or below the k-th smallest z, k = ⌊quantile·(m − 1)⌋ of the m finite points in the
    crop. Those points are the first c of the sorted z (c of them at or below z_(k)), so their
    lower median is the ⌊(c − 1)/2⌋-th order statistic of all of them (z_(k) itself when that
    index is at least k: ties).
    """
    cells = np.empty(len(xyz), dtype=np.int32)
    z = np.empty(len(xyz), dtype=np.float32)
    m = 0
    for i in range(len(xyz)):
        x, y, zi = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        fx = np.floor((x + half_m) / cell_m)
        fy = np.floor((y + half_m) / cell_m)
        finite = np.isfinite(x) & np.isfinite(y) & np.isfinite(zi)
        keep = finite & (fx >= 0) & (fx < n) & (fy >= 0) & (fy < n)
        cells[m] = np.int32(fy) * np.int32(n) + np.int32(fx) if keep else np.int32(0)
        z[m] = zi
        m += keep  # branch-free: the next point overwrites a dropped one
    if m == 0:
        return
    keys = _sortable_keys(z[:m])
    k = math.floor(quantile * (m - 1))
    z_k = _key_float(_select(keys, k))
    c = 0
    for i in range(m):
        if z[i] <= z_k:
            c += 1
    index = (c - 1) // 2
    floor_z = z_k if index >= k else _key_float(_select(keys, index))
    flat = image.reshape(-1)
    for i in range(m):
        height = z[i] - floor_z
        # A store whatever the test says: a branch on it would be mispredicted half the time.
        flat[cells[i]] |= (height >= lo_m) & (height < hi_m)


@numba.njit(cache=True, nogil=True)
def _sortable_keys(z: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``(m,)`` uint32 keys of finite float32 ``z`` in the same order: a negative float with
    all its bits flipped, a positive one with its sign bit set."""
    bits = z.view(np.uint32)
    keys = np.empty(len(z), dtype=np.uint32)
    for i in range(len(z)):
        b = bits[i]
        keys[i] = (
            b ^ np.uint32(0xFFFFFFFF) if b >= np.uint32(0x80000000) else b | np.uint32(0x80000000)
        )
    return keys


@numba.njit(cache=True, nogil=True)
def _key_float(key: np.uint32) -> np.float32:  # pragma: no cover
    """The float32 of a :func:`_sortable_keys` key."""
    b = key ^ np.uint32(0x80000000) if key >= np.uint32(0x80000000) else key ^ np.uint32(0xFFFFFFFF)
    return np.float32(np.array([b], dtype=np.uint32).view(np.float32)[0])


@numba.njit(cache=True, nogil=True)
def _select(keys: np.ndarray, rank: int) -> np.uint32:  # pragma: no cover
    """The ``rank``-th smallest (from 0) of uint32 ``keys``: a radix selection, 11 bits at a
    time from the top, each keeping the keys of the digit that holds the rank (on a scan's
    heights 3× as fast as ``np.partition``, which moves every key)."""
    candidates = keys
    for shift, width in ((21, 11), (10, 11), (0, 10)):
        mask = (1 << width) - 1
        counts = np.zeros(1 << width, dtype=np.int64)
        for key in candidates:
            counts[(key >> shift) & mask] += 1
        digit = 0
        while rank >= counts[digit]:
            rank -= counts[digit]
            digit += 1
        if counts[digit] == len(candidates):  # all share this digit (ties): nothing to drop
            continue
        kept = np.empty(len(candidates), dtype=np.uint32)
        j = 0
        for key in candidates:  # every key stored, the digit's kept: no branch to mispredict
            kept[j] = key
            j += (key >> shift) & mask == digit
        candidates = kept[:j]
    return np.uint32(candidates[0])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _quadrupled_gradient_sums(image: np.ndarray) -> tuple[float, float]:  # pragma: no cover
    """Σ w sin 4θ and Σ w cos 4θ over the Sobel gradients of ``image (H, W)`` (``conv2d``'s
    cross-correlation with zero padding): with g = gx + i·gy, w·e^{4iθ} = g⁴ / |g|²."""
    h, w = image.shape
    p = np.zeros((h + 2, w + 2), dtype=np.int32)  # p[iy + 1, ix + 1] = image[iy, ix]
    p[1:-1, 1:-1] = image
    s = 0.0
    c = 0.0
    for iy in range(h):
        for ix in range(w):
            gx = (
                (p[iy, ix + 2] - p[iy, ix])
                + 2 * (p[iy + 1, ix + 2] - p[iy + 1, ix])
                + (p[iy + 2, ix + 2] - p[iy + 2, ix])
            )
            gy = (p[iy + 2, ix] + 2 * p[iy + 2, ix + 1] + p[iy + 2, ix + 2]) - (
                p[iy, ix] + 2 * p[iy, ix + 1] + p[iy, ix + 2]
            )
            gx2, gy2 = gx * gx, gy * gy
            if gx2 + gy2 > 0:
                c += (gx2 * gx2 - 6 * gx2 * gy2 + gy2 * gy2) / (gx2 + gy2)
                s += 4 * gx * gy * (gx2 - gy2) / (gx2 + gy2)
    return s, c
