"""The record a training step consumes: B scans, their motion samples and frequency targets.

:func:`collate` pads per-scan samples (:class:`ScanSample`) into a :class:`Batch`; a torch
``DataLoader`` can use it as ``collate_fn``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class Batch:
    """B training (or evaluation) scans with their targets, all in each scan's base frame.

    Motion samples are padded to the longest scan's M; ``motion_mask`` marks the real ones.
    """

    points: Sequence[Tensor] | None
    """B clouds ``(N_b, 3|4)`` x, y, z[, intensity]; or None when ``occupancy`` is given."""
    occupancy: Tensor | None
    """``(B, 1, H, W)`` occupancy images for ``input: occupancy`` models (else None: such a
    model then builds them from ``points``)."""
    motion_xy: Tensor
    """``(B, M, 2)`` motion sample positions, metres."""
    motion_speed_mps: Tensor
    """``(B, M)`` speeds."""
    motion_heading_rad: Tensor
    """``(B, M)`` headings in [0, 2π), counter-clockwise from the base +x axis."""
    motion_mask: Tensor
    """``(B, M)`` bool, True for real samples."""
    frequency_score: Tensor | None = None
    """``(B, H, W)`` target frequency s ∈ [0, 1] on the BEV grid (needed by frequency losses)."""
    visible: Tensor | None = None
    """``(B, H, W)`` bool visibility mask m (needed by the PU and PNi losses)."""
    frequency_valid: Tensor | None = None
    """``(B, H, W)`` bool, False for cells without a frequency label (e.g. the corners a
    rotation brings in from outside the crop); None means every cell is labelled."""

    @classmethod
    def from_flat(
        cls,
        batch_size: int,
        points: Tensor,
        points_batch: Tensor,
        sample_xy: Tensor,
        sample_speed_mps: Tensor,
        sample_heading_rad: Tensor,
        sample_batch: Tensor,
        frequency_score: Tensor | None = None,
        visible: Tensor | None = None,
        occupancy: Tensor | None = None,
    ) -> Batch:
        """A batch from concatenated clouds ``(P, 4)`` and samples ``(S, ...)`` with item indices.

        ``points_batch (P,)`` and ``sample_batch (S,)`` say which of the ``batch_size`` scans each
        point and sample belongs to (samples of one scan keep their order). Maps are
        ``(B, H, W)``; ``occupancy`` may be ``(B, H, W)`` or ``(B, 1, H, W)``.
        """
        clouds = [points[points_batch == b] for b in range(batch_size)]
        counts = torch.bincount(sample_batch, minlength=batch_size)  # (B,)
        m = int(counts.max()) if len(sample_batch) else 0
        order = torch.argsort(sample_batch, stable=True)
        item = sample_batch[order]
        slot = torch.arange(len(item), device=item.device) - (counts.cumsum(0) - counts)[item]
        xy = sample_xy.new_zeros(batch_size, m, 2)
        speed = sample_speed_mps.new_zeros(batch_size, m)
        heading = sample_heading_rad.new_zeros(batch_size, m)
        mask = torch.zeros(batch_size, m, dtype=torch.bool, device=sample_xy.device)
        xy[item, slot] = sample_xy[order]
        speed[item, slot] = sample_speed_mps[order]
        heading[item, slot] = sample_heading_rad[order]
        mask[item, slot] = True
        if occupancy is not None and occupancy.ndim == 3:
            occupancy = occupancy[:, None]
        return cls(
            points=clouds,
            occupancy=None if occupancy is None else occupancy.float(),
            motion_xy=xy,
            motion_speed_mps=speed,
            motion_heading_rad=heading,
            motion_mask=mask,
            frequency_score=frequency_score,
            visible=None if visible is None else visible.bool(),
        )

    def to(self, device: torch.device | str) -> Batch:
        """The same batch on ``device``."""

        def move(t: Tensor | None) -> Tensor | None:
            return None if t is None else t.to(device)

        return Batch(
            points=None if self.points is None else [p.to(device) for p in self.points],
            occupancy=move(self.occupancy),
            motion_xy=self.motion_xy.to(device),
            motion_speed_mps=self.motion_speed_mps.to(device),
            motion_heading_rad=self.motion_heading_rad.to(device),
            motion_mask=self.motion_mask.to(device),
            frequency_score=move(self.frequency_score),
            visible=move(self.visible),
            frequency_valid=move(self.frequency_valid),
        )


@dataclass(frozen=True)
class ScanSample:
    """One scan and its targets, in its base frame, as a dataset yields it."""

    points: Tensor
    """``(N, 3|4)`` float x, y, z[, intensity]."""
    motion: Tensor
    """``(M, 4)`` motion samples: x, y (m), speed (m/s), heading (rad, [0, 2π))."""
    frequency_score: Tensor | None = None
    """``(H, W)`` target frequency s ∈ [0, 1] on the BEV grid."""
    visible: Tensor | None = None
    """``(H, W)`` bool visibility mask m."""
    occupancy: Tensor | None = None
    """``(1, H, W)`` occupancy image, for occupancy-input models (else built from points)."""
    frequency_valid: Tensor | None = None
    """``(H, W)`` bool, False for cells without a frequency label; None: all labelled."""


def collate(samples: Sequence[ScanSample]) -> Batch:
    """Stack scans into a :class:`Batch`, padding motion samples to the longest scan."""
    if not samples:
        raise ValueError("cannot collate an empty list of scans")
    b = len(samples)
    m = max(len(s.motion) for s in samples)
    motion = torch.zeros(b, m, 4, dtype=torch.float32)
    mask = torch.zeros(b, m, dtype=torch.bool)
    for i, s in enumerate(samples):
        if s.motion.ndim != 2 or s.motion.shape[1] != 4:
            raise ValueError(f"scan {i}: motion must be (M, 4), got {tuple(s.motion.shape)}")
        motion[i, : len(s.motion)] = s.motion
        mask[i, : len(s.motion)] = True

    def stack(name: str) -> Tensor | None:
        values = [getattr(s, name) for s in samples]
        if all(v is None for v in values):
            return None
        if any(v is None for v in values):
            raise ValueError(f"some scans have {name} and some do not")
        return torch.stack(values)

    return Batch(
        points=[s.points for s in samples],
        occupancy=stack("occupancy"),
        motion_xy=motion[..., :2],
        motion_speed_mps=motion[..., 2],
        motion_heading_rad=motion[..., 3],
        motion_mask=mask,
        frequency_score=stack("frequency_score"),
        visible=stack("visible"),
        frequency_valid=_stack_valid(samples),
    )


def _stack_valid(samples: Sequence[ScanSample]) -> Tensor | None:
    """Validity masks, all-True for scans that have a score map but no mask."""
    if all(s.frequency_valid is None for s in samples):
        return None
    masks = []
    for i, s in enumerate(samples):
        if s.frequency_valid is not None:
            masks.append(s.frequency_valid.bool())
        elif s.frequency_score is not None:
            masks.append(torch.ones_like(s.frequency_score, dtype=torch.bool))
        else:
            raise ValueError(f"scan {i} has frequency_valid but no frequency_score")
    return torch.stack(masks)
