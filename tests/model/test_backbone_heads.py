from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from egonemo.mixture import SWGMM
from egonemo.model.backbone import BEVBackbone, backbone_receptive_field, backbone_receptive_field_m
from egonemo.model.bev import BEVGrid, bilinear_sample
from egonemo.model.heads import FrequencyHead, MotionHead, mixture_raw
from egonemo.model.occupancy import OccupancyEncoder, estimate_floor_z, occupancy_image

GRID = BEVGrid()


def test_backbone_keeps_the_bev_shape() -> None:
    net = BEVBackbone(5, block_channels=(4, 6, 8), block_layers=(1, 1, 2), out_channels=7)
    out = net(torch.randn(2, 5, 100, 100))
    assert out.shape == (2, 7, 100, 100)


def test_backbone_pads_a_bev_that_is_not_a_multiple_of_its_stride() -> None:
    # Stride 8 on 100 cells: the input is padded with empty cells to 104 and cropped back.
    torch.manual_seed(0)
    net = BEVBackbone(3, block_channels=(4, 4, 4, 4), block_layers=(1, 1, 1, 1)).eval()
    x = torch.randn(1, 3, 100, 100)
    out = net(x)
    assert out.shape == (1, 64, 100, 100)
    padded = net(torch.nn.functional.pad(x, (0, 4, 0, 4)))
    assert torch.equal(out, padded[..., :100, :100])


def test_receptive_field_default_is_several_metres() -> None:
    assert backbone_receptive_field((3, 5, 5)) == 61
    assert backbone_receptive_field_m((3, 5, 5), 0.2) == pytest.approx(12.2)


def test_receptive_field_matches_the_gradient_support() -> None:
    # The input cells that influence one output cell are those of the coarsest path.
    torch.manual_seed(5)
    net = BEVBackbone(3, block_channels=(6, 6, 6), block_layers=(1, 2, 2), up_channels=6)
    net.eval()
    x = torch.rand(1, 3, 48, 48, requires_grad=True)
    net(x)[0, :, 24, 24].sum().backward()  # type: ignore[no-untyped-call]
    assert x.grad is not None
    cols = (x.grad[0].abs().sum(dim=(0, 1)) > 0).nonzero().flatten()
    assert int(cols.max() - cols.min() + 1) == backbone_receptive_field((1, 2, 2)) == 21


def test_motion_head_starts_at_its_bias_mixture() -> None:
    head = MotionHead(GRID, in_channels=4, hidden=(8, 8), num_components=3)
    bev = torch.randn(2, 4, 100, 100)
    raw = head(bev, torch.zeros(2, 5, 2))
    assert raw.shape == (2, 5, 18)
    mix = SWGMM.from_raw(raw, 3)
    assert mix.batch_shape == (2, 5)
    # The small last layer keeps the start near SWGMM.raw_bias_init: even weights, 1 m/s.
    assert torch.allclose(mix.weights, torch.full_like(mix.weights, 1 / 3), atol=0.1)
    assert torch.allclose(mix.mean_speed, torch.ones_like(mix.mean_speed), atol=0.3)


def test_vector_heading_is_the_angle_of_its_two_outputs() -> None:
    # One component: logit, speed, (hx, hy) = (0, 2), log-variances, correlation → heading π/2.
    out = torch.tensor([[0.5, 1.0, 0.0, 2.0, -1.0, -2.0, 0.3]])
    raw = mixture_raw(out, 1, "vector")
    assert torch.allclose(raw, torch.tensor([[0.5, 1.0, math.pi / 2, -1.0, -2.0, 0.3]]))
    assert torch.equal(mixture_raw(raw, 1, "angle"), raw)


def test_vector_and_angle_heads_start_at_the_same_headings() -> None:
    bev = torch.zeros(1, 4, 100, 100)  # zero features: the output is the last layer's bias
    xy = torch.zeros(1, 1, 2)
    vector = SWGMM.from_raw(MotionHead(GRID, 4, (8,), 3, heading="vector")(bev, xy), 3)
    angle = SWGMM.from_raw(MotionHead(GRID, 4, (8,), 3, heading="angle")(bev, xy), 3)
    # Evenly spread: (k + 0.5) · 2π / 3, up to the first layer's ReLU of its own bias.
    expected = torch.tensor([1.0, 3.0, 5.0]) * math.pi / 3
    assert torch.allclose(angle.mean_heading[0, 0], expected, atol=0.3)
    assert torch.allclose(vector.mean_heading[0, 0], expected, atol=0.3)


def test_frequency_head_layout() -> None:
    head = FrequencyHead(in_channels=64)
    convs = [m for m in head.modules() if isinstance(m, nn.Conv2d)]
    assert [c.out_channels for c in convs] == [128, 64, 64, 1]
    assert [c.kernel_size[0] for c in convs] == [3, 3, 1, 1]
    assert sum(isinstance(m, nn.BatchNorm2d) for m in head.modules()) == 2
    logits = head(torch.randn(1, 64, 100, 100))
    assert logits.shape == (1, 100, 100)


def test_floor_estimate_and_occupancy_band() -> None:
    # Floor at z = -0.7 everywhere near the robot, a wall at x = 3 from the floor to 2.5 m up
    # (z −0.7 … 1.8), and a ceiling 3 m up at the far corner.
    floor = torch.stack(
        [torch.linspace(-5, 5, 400), torch.linspace(-4, 4, 400), torch.full((400,), -0.7)], 1
    )
    heights = torch.linspace(-0.7, 1.8, 26)
    wall = torch.stack([torch.full((26,), 3.05), torch.full((26,), 1.05), heights], 1)
    ceiling = torch.tensor([[-8.0, -8.0, 2.3]])
    stray = torch.tensor([[float("nan"), 0.0, 0.5], [1.0, float("inf"), 0.5]])
    cloud = torch.cat([floor, wall, ceiling, stray])
    assert estimate_floor_z(cloud).item() == pytest.approx(-0.7)
    image = occupancy_image([cloud, torch.zeros(0, 3)], GRID, (0.3, 2.0))
    assert image.shape == (2, 1, 100, 100)
    ix, iy = int((3.05 + 10) / 0.2), int((1.05 + 10) / 0.2)
    assert image[0, 0, iy, ix] == 1  # the wall
    assert image[0].sum() == 1  # not the floor, not the ceiling
    assert image[1].sum() == 0
    assert OccupancyEncoder((4, 6))(image).shape == (2, 6, 100, 100)


def _fine_centres_in(coarse: BEVGrid, fine: BEVGrid) -> torch.Tensor:
    """(1, n·n, 2) the fine grid's cell centres, row-major [iy, ix] (to read the coarse map)."""
    return fine.centres_xy().reshape(1, -1, 2)


def test_lean_backbone_upsamples_its_half_resolution_map_bilinearly() -> None:
    # output_stride = 2: the fused map is at 0.4 m (50 × 50); the output is that map read
    # bilinearly at the 0.2 m cell centres, which bilinear_sample on a 0.4 m grid gives
    # independently of torch's interpolate.
    torch.manual_seed(1)
    net = BEVBackbone(
        3, block_channels=(4, 4, 4, 4), block_layers=(1, 1, 1, 1), up_channels=4, output_stride=2
    ).eval()
    fused: list[torch.Tensor] = []
    net.fuse.register_forward_hook(lambda _m, _i, out: fused.append(out))
    out = net(torch.randn(1, 3, 100, 100))
    assert out.shape == (1, 64, 100, 100)
    assert fused[0].shape == (1, 64, 56, 56)  # 100 padded to 112 (stride 16), halved
    coarse = fused[0][..., :50, :50]
    expected = bilinear_sample(
        coarse, _fine_centres_in(BEVGrid(cell_m=0.4), GRID), BEVGrid(cell_m=0.4)
    )
    assert torch.allclose(out[0].permute(1, 2, 0).reshape(-1, 64), expected[0], atol=1e-5)


def test_lean_receptive_field_matches_the_gradient_support() -> None:
    # The coarsest path starts with a stride-2 conv: (1, 2, 2) → 39 cells for one cell of the
    # 0.4 m map. Output cell 48 blends 0.4 m cells 23 and 24 (48 / 2 - 0.25 = 23.75), which
    # the ×4 transposed conv takes from two different stride-8 cells (23 // 4 = 5, 24 // 4 =
    # 6), 8 input cells apart: 39 + 8.
    torch.manual_seed(5)
    net = BEVBackbone(
        3, block_channels=(6, 6, 6), block_layers=(1, 2, 2), up_channels=6, output_stride=2
    ).eval()
    x = torch.rand(1, 3, 96, 96, requires_grad=True)
    net(x)[0, :, 48, 48].sum().backward()  # type: ignore[no-untyped-call]
    assert x.grad is not None
    cols = (x.grad[0].abs().sum(dim=(0, 1)) > 0).nonzero().flatten()
    assert backbone_receptive_field((1, 2, 2), output_stride=2) == 39
    assert int(cols.max() - cols.min() + 1) == 39 + 8
    assert backbone_receptive_field_m((1, 2, 2), 0.2, output_stride=2) == pytest.approx(7.8)


def test_lean_frequency_head_runs_at_half_resolution() -> None:
    # Features constant over 2 × 2 cells average back to the coarse map exactly; the logits
    # are the stride-1 CNN's on that coarse map, read bilinearly at the fine cell centres.
    torch.manual_seed(2)
    lean = FrequencyHead(in_channels=4, channels=(8, 8, 8), stride=2).eval()
    coarse_in = torch.randn(1, 4, 50, 50)
    fine_in = coarse_in.repeat_interleave(2, dim=2).repeat_interleave(2, dim=3)
    logits = lean(fine_in)
    assert logits.shape == (1, 100, 100)
    coarse_logits = lean.cnn(coarse_in)  # (1, 1, 50, 50)
    grid = BEVGrid(cell_m=0.4)
    expected = bilinear_sample(coarse_logits, _fine_centres_in(grid, GRID), grid)
    assert torch.allclose(logits.reshape(-1), expected.reshape(-1), atol=1e-5)
    with pytest.raises(ValueError, match="stride must be 1 or 2"):
        FrequencyHead(in_channels=4, stride=4)


@pytest.mark.parametrize("n", [1, 2, 11, 1000])
@pytest.mark.parametrize("quantile", [0.0, 0.1, 0.5, 1.0])
def test_floor_estimate_is_the_median_below_torchs_quantile(n: int, quantile: float) -> None:
    # The order-statistic selection keeps exactly the points at or below torch.quantile's
    # interpolated quantile, ties included (heights on a 0.5 m lattice have many).
    gen = torch.Generator().manual_seed(n)
    for z in (torch.randn(n, generator=gen), torch.round(torch.randn(n, generator=gen) * 2) / 2):
        cloud = torch.column_stack([torch.zeros(n), torch.zeros(n), z])
        want = z[z <= torch.quantile(z, quantile)].median()
        assert torch.equal(estimate_floor_z(cloud, quantile), want)
