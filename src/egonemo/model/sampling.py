"""Grid sampling (GS, paper §3.2): at most one motion sample per spatial cell per scan.

Slow and standing pedestrians leave many samples at the same spot; GS keeps one random sample
per occupied cell so that each place counts once. The one implementation: the training dataset
(:mod:`egonemo.data.dataset`) calls it on each item as a one-scan batch, and
:meth:`egonemo.model.network.EgoNeMo.training_losses` on a whole batch. Cells are
``floor(xy / cell_m)`` about the sensor (the BEV cells when ``cell_m`` divides the 10 m half
crop). Drawn from an explicit generator, so the choice is reproducible from its seed: every
sample gets a uniform key and the smallest key of each (scan, cell) wins.
"""

from __future__ import annotations

import torch
from torch import Tensor


def grid_sampling_mask(
    xy: Tensor, mask: Tensor, cell_m: float, generator: torch.Generator | None = None
) -> Tensor:
    """The samples GS keeps: ``xy (B, M, 2)`` m, ``mask (B, M)`` → ``(B, M)`` bool ⊆ ``mask``.

    Draws one uniform number per sample in ``mask`` from ``generator`` (CPU), in order.
    """
    b, m = mask.shape
    if m == 0:
        return mask.clone()
    cell = torch.floor(xy / cell_m).long()[mask]  # (V, 2)
    if cell.shape[0] == 0:
        return mask.clone()
    # One int64 key per (scan, cx, cy) over the occupied cells' bounding box (positions can be
    # anywhere, so no fixed grid), compacted to dense ids: a 1-D unique, ~10× faster than
    # torch.unique(dim=0) on the three columns, and the same groups.
    scan = torch.arange(b, device=xy.device)[:, None].expand(b, m)[mask]  # (V,)
    low = cell.min(dim=0).values
    span = cell.max(dim=0).values - low + 1  # (2,)
    keys = (scan * span[0] + (cell[:, 0] - low[0])) * span[1] + (cell[:, 1] - low[1])  # (V,)
    _, group = torch.unique(keys, return_inverse=True)  # (V,)
    rand = torch.rand(keys.shape[0], generator=generator, dtype=torch.float64)
    rand = rand.to(xy.device)
    best = torch.full((int(group.max()) + 1,), 2.0, dtype=torch.float64, device=xy.device)
    best = best.scatter_reduce(0, group, rand, "amin", include_self=True)
    keep_valid = rand == best[group]  # (V,) exactly one per group (ties have probability 0)
    out = torch.zeros_like(mask)
    out[mask] = keep_valid
    return out
