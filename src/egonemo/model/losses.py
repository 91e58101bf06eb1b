"""The training losses of the paper (§3.2), one function per equation.

Every loss is computed per scan j and then averaged over the scans of the batch that have
something to score, so a scan with many motion samples or a large visible area does not
outweigh the others (the paper writes each loss per scan j).

Motion (NeMo-map's SWGMM NLL, N_j motion samples of scan j)::

    L_motion = −(1/N_j) Σ_i log p_swgmm(v_i | f_motion(x_i, z_j))

Per-cell binary cross-entropy of the frequency logit q against the score s ∈ [0, 1]::

    l(q, s) = −s log σ(q) − (1 − s) log(1 − σ(q))
            = s · softplus(−q) + (1 − s) · softplus(q)          (the stable form used here)

Frequency, three variants, with D^P = {s > 0}, D^U = {s = 0}, D^Ni = {s = 0 and m = 0}
(m the visibility mask) and r_j the visible area ratio of scan j:

    BCE:  L = (1/|D|) Σ_{i∈D} l(q_i, s_i)                    (every cell of the crop)
    PU:   L = (r_j/|D^P|) Σ_{i∈D^P} {l(q_i, s_i) − l(q_i, 0)} + (1/|D^U|) Σ_{i∈D^U} l(q_i, 0)
    PNi:  L = 1/(|D^P| + |D^Ni|) {Σ_{i∈D^P} l(q_i, s_i) + Σ_{i∈D^Ni} l(q_i, 0)}

Cells without a label (``valid`` False, e.g. the corners a rotation brings in from outside
the crop) are left out of every set, and r_j is the visible ratio of the labelled cells.

PU is the unbiased positive-unlabelled risk of du Plessis et al. (2014) with the class prior
approximated by r_j, exactly as the paper writes it. Its first term can be negative, so the
loss can go below 0 (the unbiased estimator does not clip). The non-negative PU risk of
Kiryo et al. (2017), which clips the negative-class part at 0, is *not* the paper's and is not
used. A term whose set is empty contributes 0.
"""

from __future__ import annotations

import math
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from egonemo.mixture import SWGMM

FrequencyLossKind = Literal["none", "bce", "pu", "pni"]


def bce_with_logits(q: Tensor, s: Tensor) -> Tensor:
    """l(q, s) elementwise: ``s·softplus(−q) + (1 − s)·softplus(q)`` (finite for any q)."""
    return s * F.softplus(-q) + (1.0 - s) * F.softplus(q)


def _mean_over_scans(per_scan: Tensor, has_terms: Tensor) -> Tensor:
    """Mean of ``per_scan (B,)`` over the scans with ``has_terms``; 0 (with a graph) if none."""
    weight = has_terms.to(per_scan.dtype)
    return (per_scan * weight).sum() / weight.sum().clamp_min(1.0)


def motion_nll(mixture: SWGMM, speed_mps: Tensor, heading_rad: Tensor, mask: Tensor) -> Tensor:
    """L_motion averaged over scans: mixture ``(B, M)``, samples ``(B, M)``, ``mask (B, M)``.

    Padding (``mask`` False) is ignored; scans without samples are left out of the mean.
    """
    # Padding may hold anything (NaN included): replace it before it reaches the density,
    # because NaN · 0 is still NaN in the backward pass.
    speed = torch.where(mask, speed_mps, torch.ones_like(speed_mps))
    heading = torch.where(mask, heading_rad, torch.zeros_like(heading_rad))
    nll = -mixture.log_prob(speed, heading)  # (B, M)
    nll = torch.where(mask, nll, torch.zeros_like(nll))
    valid = mask.to(nll.dtype)
    count = valid.sum(dim=1)  # (B,) N_j
    per_scan = nll.sum(dim=1) / count.clamp_min(1.0)
    return _mean_over_scans(per_scan, count > 0)


def cell_averaged_motion_nll(
    mixture: SWGMM,
    xy: Tensor,
    speed_mps: Tensor,
    heading_rad: Tensor,
    mask: Tensor,
    region_m: float = 10.0,
    cell_m: float = 0.5,
) -> tuple[Tensor, Tensor]:
    """The paper's evaluation NLL of each scan, batched: per-scan means of per-cell means.

    ``mixture (B, M)``, positions ``xy (B, M, 2)`` in the base frame, samples and ``mask``
    ``(B, M)``; only the samples in the central ``region_m`` square count, in ``cell_m``
    cells (as :func:`egonemo.model.evaluation.cell_averaged_nll`). Returns the per-scan
    values ``(B,)`` and whether each scan had a sample there ``(B,)``.
    """
    n = round(region_m / cell_m)
    ij = torch.floor((xy + 0.5 * region_m) / cell_m).long()  # (B, M, 2)
    inside = mask & ((ij >= 0) & (ij < n)).all(dim=-1)
    speed = torch.where(inside, speed_mps, torch.ones_like(speed_mps))
    heading = torch.where(inside, heading_rad, torch.zeros_like(heading_rad))
    nll = torch.where(inside, -mixture.log_prob(speed, heading), torch.zeros_like(speed))
    cell = (ij[..., 1] * n + ij[..., 0]).clamp(0, n * n - 1)  # (B, M)
    sums = torch.zeros(len(xy), n * n, dtype=nll.dtype, device=nll.device)
    counts = torch.zeros_like(sums)
    sums.scatter_add_(1, cell, nll)
    counts.scatter_add_(1, cell, inside.to(nll.dtype))
    filled = counts > 0
    cell_mean = sums / counts.clamp_min(1.0)
    num_cells = filled.sum(dim=1)
    per_scan = (cell_mean * filled).sum(dim=1) / num_cells.clamp_min(1)
    return per_scan, num_cells > 0


def heading_bin_cross_entropy(logits: Tensor, heading_rad: Tensor, mask: Tensor) -> Tensor:
    """Cross-entropy of heading bins, averaged over scans (an auxiliary loss, not the paper's).

    ``logits (B, M, bins)`` over equal bins of [0, 2π) (bin k: [2πk/bins, 2π(k+1)/bins)),
    headings and ``mask`` ``(B, M)``. Like Bayesian floor fields' direction counts, its
    gradient does not shrink with the width of the predicted mixture.
    """
    bins = logits.shape[-1]
    target = torch.floor(torch.remainder(heading_rad, 2 * math.pi) / (2 * math.pi / bins))
    target = torch.where(mask, target.long().clamp(0, bins - 1), torch.zeros_like(target).long())
    ce = torch.nn.functional.cross_entropy(logits.transpose(1, 2), target, reduction="none")
    ce = torch.where(mask, ce, torch.zeros_like(ce))
    count = mask.sum(dim=1).to(ce.dtype)
    return _mean_over_scans(ce.sum(dim=1) / count.clamp_min(1.0), count > 0)


def frequency_bce(logits: Tensor, score: Tensor, valid: Tensor | None = None) -> Tensor:
    """Plain BCE over the cells of each scan (all cells, or those where ``valid``).

    ``logits``, ``score`` and ``valid`` are ``(B, H, W)``.
    """
    keep = torch.ones_like(score, dtype=torch.bool) if valid is None else valid.bool()
    loss = torch.where(keep, bce_with_logits(logits, score), torch.zeros_like(logits))
    count = keep.flatten(1).sum(1).to(logits.dtype)  # (B,)
    return _mean_over_scans(loss.flatten(1).sum(1) / count.clamp_min(1.0), count > 0)


def _labelled(score: Tensor, valid: Tensor | None) -> Tensor:
    """``(B, HW)`` bool: the cells that take part in the frequency loss."""
    if valid is None:
        return torch.ones(score.shape[0], score[0].numel(), dtype=torch.bool, device=score.device)
    return valid.flatten(1).bool()


def visible_ratio(visible: Tensor, valid: Tensor | None = None) -> Tensor:
    """r_j: the fraction of (labelled) cells that are visible, ``(B, H, W)`` → ``(B,)``."""
    keep = _labelled(visible, valid)
    seen = (visible.flatten(1).bool() & keep).sum(1).to(torch.get_default_dtype())
    return seen / keep.sum(1).clamp_min(1).to(seen.dtype)


def frequency_pu(
    logits: Tensor,
    score: Tensor,
    visible: Tensor,
    prior: Tensor | None = None,
    valid: Tensor | None = None,
) -> Tensor:
    """The paper's unbiased PU loss (may be negative); inputs ``(B, H, W)``.

    ``prior`` ``(B,)`` is r_j; by default the visible area ratio of ``visible``.
    """
    r = visible_ratio(visible, valid) if prior is None else prior
    r = r.to(device=logits.device, dtype=logits.dtype)
    keep = _labelled(score, valid)
    pos = (score > 0).flatten(1) & keep  # (B, HW) D^P
    unl = (score <= 0).flatten(1) & keep  # D^U
    q, s = logits.flatten(1), score.flatten(1)
    l_pos = bce_with_logits(q, s)
    l_neg = bce_with_logits(q, torch.zeros_like(s))
    zero = torch.zeros_like(q)
    n_pos = pos.sum(1).to(q.dtype)
    n_unl = unl.sum(1).to(q.dtype)
    pos_term = r * torch.where(pos, l_pos - l_neg, zero).sum(1) / n_pos.clamp_min(1.0)
    unl_term = torch.where(unl, l_neg, zero).sum(1) / n_unl.clamp_min(1.0)
    return _mean_over_scans(pos_term + unl_term, (n_pos + n_unl) > 0)


def frequency_pni(
    logits: Tensor, score: Tensor, visible: Tensor, valid: Tensor | None = None
) -> Tensor:
    """The paper's PNi loss: positives, and invisible unlabelled cells as negatives.

    Visible unlabelled cells (maybe positive, never observed long enough) are left out.
    Inputs ``(B, H, W)``.
    """
    q, s = logits.flatten(1), score.flatten(1)  # (B, HW)
    keep = _labelled(score, valid)
    pos = (s > 0) & keep  # D^P
    neg = (s <= 0) & keep & (~visible.flatten(1).bool())  # D^Ni
    loss = torch.where(pos, bce_with_logits(q, s), torch.zeros_like(q))
    loss = loss + torch.where(neg, bce_with_logits(q, torch.zeros_like(s)), torch.zeros_like(q))
    count = (pos | neg).sum(1).to(q.dtype)  # |D^P| + |D^Ni|
    return _mean_over_scans(loss.sum(1) / count.clamp_min(1.0), count > 0)


def frequency_loss(
    kind: FrequencyLossKind,
    logits: Tensor,
    score: Tensor,
    visible: Tensor | None,
    valid: Tensor | None = None,
) -> Tensor:
    """Dispatch to the frequency loss of a preset (``"none"`` is not a loss)."""
    if kind == "bce":
        return frequency_bce(logits, score, valid)
    if visible is None:
        raise ValueError(f"the {kind!r} frequency loss needs the visibility mask")
    if kind == "pu":
        return frequency_pu(logits, score, visible, valid=valid)
    if kind == "pni":
        return frequency_pni(logits, score, visible, valid)
    raise ValueError(f"unknown frequency loss {kind!r} (expected bce, pu or pni)")
