from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import pytest
import torch

from egonemo.model.batch import Batch, ScanSample, collate
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import PRESET_NAMES, EgoNeMoConfig


def _scan(gen: torch.Generator, n_motion: int) -> ScanSample:
    points = (torch.rand(3000, 4, generator=gen) * 2 - 1) * torch.tensor([10.0, 10.0, 1.5, 1.0])
    motion = torch.cat(
        [
            (torch.rand(n_motion, 2, generator=gen) * 2 - 1) * 8,
            torch.rand(n_motion, 1, generator=gen) + 0.5,
            torch.rand(n_motion, 1, generator=gen) * 2 * math.pi,
        ],
        1,
    )
    score = torch.rand(100, 100, generator=gen) * (torch.rand(100, 100, generator=gen) > 0.8)
    visible = torch.rand(100, 100, generator=gen) > 0.4
    return ScanSample(points, motion, score, visible)


def test_collate_pads_motion_samples() -> None:
    gen = torch.Generator().manual_seed(0)
    batch = collate([_scan(gen, 5), _scan(gen, 2)])
    assert batch.motion_xy.shape == (2, 5, 2)
    assert batch.motion_mask.sum(1).tolist() == [5, 2]
    assert batch.frequency_score is not None and batch.frequency_score.shape == (2, 100, 100)
    with pytest.raises(ValueError, match="some scans have frequency_score"):
        collate([_scan(gen, 1), ScanSample(torch.zeros(1, 4), torch.zeros(1, 4))])


@pytest.mark.parametrize("input", ["points", "occupancy"])
@pytest.mark.parametrize("name", PRESET_NAMES)
def test_every_preset_trains_one_step(
    name: str, input: str, make_config: Callable[..., EgoNeMoConfig]
) -> None:
    cfg = make_config(name, input)
    model = EgoNeMo(cfg.model)
    gen = torch.Generator().manual_seed(1)
    batch = collate([_scan(gen, 40), _scan(gen, 3)])
    out = model(batch)
    assert out.bev.shape == (2, 8, 100, 100)
    assert out.mixture.batch_shape == (2, 40)
    assert (out.frequency_logits is None) == (name == "motion")
    losses = model.training_losses(batch, cfg.loss, gen)
    assert torch.isfinite(losses.total)
    if name == "motion":
        assert losses.frequency.item() == 0
    losses.total.backward()  # type: ignore[no-untyped-call]
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)


def test_occupancy_model_accepts_images_and_points_model_refuses_them(
    make_config: Callable[..., EgoNeMoConfig],
) -> None:
    occ = EgoNeMo(make_config("motion", "occupancy").model)
    assert occ.encode(torch.zeros(1, 1, 100, 100)).shape == (1, 8, 100, 100)
    pts = EgoNeMo(make_config("motion", "points").model)
    with pytest.raises(ValueError, match="takes point clouds"):
        pts.encode(torch.zeros(1, 1, 100, 100))
    # A batch carrying both: each model takes its own input.
    gen = torch.Generator().manual_seed(4)
    scan = _scan(gen, 3)
    both = collate([ScanSample(scan.points, scan.motion, occupancy=torch.ones(1, 100, 100))])
    pts.eval()
    occ.eval()
    with torch.no_grad():
        torch.testing.assert_close(pts(both).bev, pts.encode([scan.points]))
        torch.testing.assert_close(occ(both).bev, occ.encode(torch.ones(1, 1, 100, 100)))


def test_motion_reads_padding_at_the_origin(make_config: Callable[..., EgoNeMoConfig]) -> None:
    model = EgoNeMo(make_config("motion").model).eval()
    bev = torch.randn(1, 8, 100, 100)
    xy = torch.tensor([[[1.0, 2.0], [float("nan"), float("nan")]]])
    mix = model.motion(bev, xy, torch.tensor([[True, False]]))
    at_origin = model.motion(bev, torch.zeros(1, 1, 2))
    torch.testing.assert_close(mix.mean_speed[0, 1], at_origin.mean_speed[0, 0])
    assert torch.isfinite(mix.mean_speed).all()


def test_gs_changes_only_the_mask(make_config: Callable[..., EgoNeMoConfig]) -> None:
    # Forty samples at one spot count once under GS: the loss equals that of a single sample.
    cfg = make_config("motion-gs-freq")
    model = EgoNeMo(cfg.model).eval()
    gen = torch.Generator().manual_seed(2)
    scan = _scan(gen, 1)
    repeated = ScanSample(
        scan.points, scan.motion.repeat(40, 1), scan.frequency_score, scan.visible
    )
    a = model.training_losses(collate([repeated]), cfg.loss, gen)
    b = model.compute_losses(model(collate([scan])), collate([scan]), cfg.loss)
    torch.testing.assert_close(a.motion, b.motion)


def test_batch_from_flat_matches_collate() -> None:
    gen = torch.Generator().manual_seed(3)
    scans = [_scan(gen, 4), _scan(gen, 0), _scan(gen, 2)]
    ref = collate(scans)
    # Concatenated layout with item indices, samples of the scans interleaved.
    motion = torch.cat([s.motion for s in scans])
    sample_batch = torch.tensor([0, 0, 0, 0, 2, 2])
    perm = torch.tensor([4, 0, 1, 5, 2, 3])
    flat = Batch.from_flat(
        3,
        torch.cat([s.points for s in scans]),
        torch.repeat_interleave(torch.arange(3), torch.tensor([len(s.points) for s in scans])),
        motion[perm, :2],
        motion[perm, 2],
        motion[perm, 3],
        sample_batch[perm],
        frequency_score=ref.frequency_score,
        visible=ref.visible,
    )
    assert ref.points is not None and flat.points is not None
    assert all(torch.equal(a, b) for a, b in zip(flat.points, ref.points, strict=True))
    for name in ("motion_xy", "motion_speed_mps", "motion_heading_rad", "motion_mask"):
        assert torch.equal(getattr(flat, name), getattr(ref, name)), name


@pytest.mark.parametrize("input", ["points", "occupancy"])
def test_lean_model_trains_and_reads_the_full_grid(
    input: str, make_config: Callable[..., EgoNeMoConfig]
) -> None:
    # output_stride = 2: the features and logits the heads and losses see are on the 0.2 m
    # grid, the convolutions at 0.4 m, and a training step has finite gradients everywhere.
    cfg = make_config("motion-gs-freq-pni", input)
    bb = dataclasses.replace(cfg.model.backbone, output_stride=2)
    model = EgoNeMo(dataclasses.replace(cfg.model, backbone=bb))
    gen = torch.Generator().manual_seed(1)
    batch = collate([_scan(gen, 40), _scan(gen, 3)])
    out = model(batch)
    assert out.bev.shape == (2, 8, 100, 100)
    assert out.frequency_logits is not None and out.frequency_logits.shape == (2, 100, 100)
    losses = model.training_losses(batch, cfg.loss, gen)
    losses.total.backward()  # type: ignore[no-untyped-call]
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    # A lean BEV map is smooth at 0.2 m: each 0.2 m cell is a blend of 0.4 m cells, so the
    # map has no more independent rows than the 50 coarse ones.
    rows = out.bev[0, 0]
    assert torch.linalg.matrix_rank(rows.double(), tol=1e-6) <= 50
